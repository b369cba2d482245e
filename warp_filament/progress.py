"""Progress of one batch on a terminal or a log: what ``run`` prints on stderr while it integrates.

``engine.simulate`` calls ``progress(done, total)`` after each kernel launch, in filament-steps of
the whole batch (runs x steps).  ``step_printer`` shows them in their own units: the steps of each
run (done / runs of total / runs) and the runs.  Before the first launch returns, Warp loads the
batch's kernels, compiling those that are not in its cache (seconds to minutes, once per machine):
the printer says so at the start and how long it took, and estimates the time left from the
stepping alone (the launches after the first), not from the compile.
"""
from __future__ import annotations

import sys
import time


def _eta(rate: float | None, left_work: float) -> str:
    """'~12.3 s left', or 'time left: after the next step' before any rate is known."""
    return f"~{left_work / rate:7.1f} s left" if rate else "time left after the next launch"


def step_printer(runs: int | None = None, stream=None, clock=time.perf_counter, every: float = 0.1):
    """A ``progress(done, total)`` callback (filament-steps) that prints steps per run and time left.

    runs: the batch's run count (None: the counts are shown as filament-steps).  On a terminal one
    line is redrawn; otherwise a line is written at each tenth (``every``) of the work and at the end.
    """
    stream = sys.stderr if stream is None else stream
    tty = stream.isatty()
    t0 = clock()
    state = {"first": None, "shown": -1.0}
    stream.write("  loading kernels (compiled on first use on this machine: up to minutes; cached later)\n")
    stream.flush()

    def show(done, total):
        now = clock()
        if state["first"] is None:                 # the first launch returned: kernels are loaded
            state["first"] = (now, done)
            stream.write(f"  kernels ready after {now - t0:.1f} s\n")
        t1, d1 = state["first"]
        rate = (done - d1) / (now - t1) if done > d1 and now > t1 else None
        frac = done / total if total else 1.0
        if not tty and frac < 1.0 and frac - state["shown"] < every:
            return
        state["shown"] = frac
        if runs:
            count = f"step {done / runs:.0f}/{total / runs:.0f} of each of {runs} runs"
        else:
            count = f"filament-step {done}/{total}"
        msg = f"  {count}  {100 * frac:5.1f} %  {now - t1:7.1f} s stepping  {_eta(rate, total - done)}"
        stream.write(("\r" + msg) if tty else (msg + "\n"))
        if tty and done >= total:
            stream.write("\n")
        stream.flush()
    return show
