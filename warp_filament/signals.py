"""SIGTERM and SIGHUP handled as SIGINT by the CLI: the signal raises ``Stopped`` (a
KeyboardInterrupt) in the main thread, so the same clean-up runs (temporary files removed by
``atomic.writing``; a batch file being written by the sweep's writer thread is finished and renamed,
so the sweep resumes bit for bit), then one line and the exit status 128 + the signal number:
130 SIGINT, 143 SIGTERM, 129 SIGHUP.
"""
from __future__ import annotations

import contextlib
import signal
import threading

HANDLED = (signal.SIGTERM, signal.SIGHUP)
WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated (SIGTERM)", signal.SIGHUP: "hung up (SIGHUP)"}


class Stopped(KeyboardInterrupt):
    """Raised by the handler of SIGTERM / SIGHUP; ``signum`` is the signal."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)


def _raise(signum, frame):
    raise Stopped(signum)


@contextlib.contextmanager
def handled():
    """Within: SIGTERM and SIGHUP raise ``Stopped`` (main thread only; elsewhere nothing changes).
    The previous handlers are restored on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _raise) for s in HANDLED}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def exit_status(exc: BaseException) -> int:
    """128 + the signal number of a ``Stopped``; 130 (SIGINT) for a plain KeyboardInterrupt."""
    return 128 + (exc.signum if isinstance(exc, Stopped) else int(signal.SIGINT))


def message(exc: BaseException) -> str:
    """The one line the CLI prints when stopped by a signal."""
    sig = exc.signum if isinstance(exc, Stopped) else signal.SIGINT
    return f"warp-filament: {WORDS.get(sig, f'stopped by signal {sig}')} (a sweep or map resumes with the same command)"
