"""Atomic, durable writes shared by every writer (run and rerun stores, sweep batch files, the merged
sweep store, map.json, plots).

A file is written to a temporary name unique to its process, ``NAME.wf-PID-RAND-HOST.partial`` in
the final folder (``temp_name``), fsynced, renamed onto its final name and the folder fsynced
(``replace``); on any failure (an exception, SIGINT / SIGTERM / SIGHUP through the CLI) the
temporary file is removed -- only this process's own (``writing``).  Every temporary name this
process holds is in ``LIVE`` so that a signal handler can remove them too (``remove_live``).

Stale temporary files (a process killed by SIGKILL, a crashed host) are removed by
``clean_stale``: one whose owner is on this host and no longer alive, one of another host (or of an
unknown name format) older than ``STALE_AGE_S``; never one of a live process of this host.

``no_clobber``: the final rename fails with FileExistsError when another process has put a file
under the final name meanwhile (a hard link then the removal of the temporary name), so that two
commands racing on one output end with one complete file and one clear message.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import socket
import time
from pathlib import Path

STALE_AGE_S = 24 * 3600.0     # a temporary file of another host (or unknown owner) older than this is stale
LIVE: set = set()             # temporary paths this process is writing now (removed on a signal)
_PATTERN = re.compile(r"^(?P<name>.+?)\.wf-(?P<pid>\d+)-(?P<rand>[0-9a-f]{8})-(?P<host>.+)\.partial$")


def _host() -> str:
    return socket.gethostname().replace("/", "_") or "host"


def temp_name(final) -> Path:
    """A temporary path next to ``final`` unique to this process: NAME.wf-PID-RAND-HOST.partial."""
    final = Path(final)
    return final.with_name(f"{final.name}.wf-{os.getpid()}-{secrets.token_hex(4)}-{_host()}.partial")


def owner(tmp) -> tuple[str, int] | None:
    """(host, pid) encoded in a temporary name of ``temp_name``; None for another format."""
    m = _PATTERN.match(Path(tmp).name)
    return None if m is None else (m["host"], int(m["pid"]))


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (a process of another user counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_stale(tmp, *, now: float | None = None, max_age_s: float = STALE_AGE_S) -> bool:
    """True when the temporary file ``tmp`` belongs to no live writer: its owner is on this host and
    dead, or (another host, an unknown name) it was last modified more than ``max_age_s`` s ago.
    A file this process is writing (``LIVE``) is never stale."""
    tmp = Path(tmp)
    if str(tmp) in LIVE:
        return False
    who = owner(tmp)
    if who is not None and who[0] == _host():
        return who[1] != os.getpid() and not pid_alive(who[1])
    try:
        age = (time.time() if now is None else now) - tmp.stat().st_mtime
    except OSError:
        return False
    return age > max_age_s


def clean_stale(folder, prefix: str = "", *, max_age_s: float = STALE_AGE_S) -> list[Path]:
    """Remove the stale temporary files ``folder/PREFIX*.partial`` (``is_stale``); returns them."""
    gone = []
    folder = Path(folder)
    if not folder.is_dir():
        return gone
    for tmp in folder.glob(f"{glob_escape(prefix)}*"):
        if tmp.name.endswith(".partial") and tmp.is_file() and is_stale(tmp, max_age_s=max_age_s):
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
                gone.append(tmp)
    return gone


def glob_escape(text: str) -> str:
    """``text`` with the glob metacharacters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", text)


def fsync_dir(folder) -> None:
    """fsync a folder, so that a rename in it is on disk (best effort: some file systems refuse)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def fsync_file(path) -> None:
    """fsync the content of the file ``path``."""
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def replace(tmp, final, *, no_clobber: bool = False, fault: str | None = None) -> Path:
    """fsync ``tmp``, rename it onto ``final``, fsync the folder; returns ``final``.  no_clobber: refuse
    (FileExistsError naming ``final``) when a file appeared under the final name meanwhile.  fault:
    the name of the fault-injection points ``FAULT:written`` / ``FAULT:renamed`` (``store.fault_point``)."""
    from .store import fault_point

    tmp, final = Path(tmp), Path(final)
    fsync_file(tmp)
    if fault:
        fault_point(f"{fault}:written")
    if no_clobber:
        _link_no_clobber(tmp, final)
    else:
        os.replace(tmp, final)
    fsync_dir(final.parent)
    if fault:
        fault_point(f"{fault}:renamed")
    return final


def _link_no_clobber(tmp: Path, final: Path) -> None:
    """Give ``tmp`` the name ``final`` unless ``final`` exists (atomically where hard links work)."""
    try:
        os.link(tmp, final)
    except FileExistsError:
        raise FileExistsError(f"{final} was written by another process while this one computed; "
                              "nothing replaced (pass --overwrite to replace it)") from None
    except OSError as e:              # no hard links here (some network / FUSE file systems)
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EXDEV, errno.EMLINK):
            raise
        if final.exists():
            raise FileExistsError(f"{final} was written by another process while this one computed; "
                                  "nothing replaced (pass --overwrite to replace it)") from None
        os.replace(tmp, final)
        return
    os.unlink(tmp)


@contextlib.contextmanager
def writing(final, *, no_clobber: bool = False, fault: str | None = None, clean: bool = True):
    """Context manager: yields a temporary path (``temp_name``) to write ``final`` into; on a normal
    exit it is made the final file (``replace``), on any exception (KeyboardInterrupt and signals
    included) it is removed.  clean: first remove the stale temporary files of ``final``."""
    final = Path(final)
    if clean:
        clean_stale(final.parent, final.name + ".")
    tmp = temp_name(final)
    LIVE.add(str(tmp))
    try:
        yield tmp
        replace(tmp, final, no_clobber=no_clobber, fault=fault)
    finally:
        LIVE.discard(str(tmp))
        with contextlib.suppress(FileNotFoundError, OSError):
            tmp.unlink()


def write_bytes(final, data: bytes, **kw) -> Path:
    """Write ``data`` to ``final`` atomically and durably (``writing``)."""
    with writing(final, **kw) as tmp:
        Path(tmp).write_bytes(data)
    return Path(final)


def write_text(final, text: str, **kw) -> Path:
    """Write the UTF-8 ``text`` to ``final`` atomically and durably (``writing``)."""
    return write_bytes(final, text.encode("utf-8"), **kw)


def remove_live() -> None:
    """Remove every temporary file this process is writing (a signal handler's clean-up)."""
    for name in list(LIVE):
        with contextlib.suppress(OSError):
            os.unlink(name)
        LIVE.discard(name)
