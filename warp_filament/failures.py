"""Bad input (exit 2) told from a failing environment (exit 74, EX_IOERR of sysexits.h): a full
disk, a quota, a read-only or vanished file system, permission lost while writing, an I/O error.
The input was fine; freeing space or restoring access and running the same command again resumes
(a sweep or map keeps its finished batches)."""
from __future__ import annotations

import errno
import re

EXIT_ENVIRONMENT = 74
ENV_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG,
              errno.ENXIO, errno.ESTALE}
_HDF5_ERRNO = re.compile(r"errno = (\d+)")


def environment_errno(exc: BaseException) -> int | None:
    """The errno of an environment failure (``ENV_ERRNOS``) carried by ``exc`` (an OSError, or an
    h5py error whose message holds "errno = N"); None for anything else (bad input included)."""
    from .scene import SceneError

    if isinstance(exc, SceneError) or not isinstance(exc, OSError):
        return None
    if isinstance(exc, (FileExistsError, FileNotFoundError, IsADirectoryError, NotADirectoryError)):
        return None
    if exc.errno in ENV_ERRNOS:
        return exc.errno
    m = _HDF5_ERRNO.search(str(exc))
    if m and int(m.group(1)) in ENV_ERRNOS:
        return int(m.group(1))
    return None


def message(exc: BaseException) -> str:
    """One line for an environment failure: what the system said, and that the input is not at fault."""
    import os

    code = environment_errno(exc)
    what = os.strerror(code) if code is not None else type(exc).__name__
    where = getattr(exc, "filename", None)
    detail = " ".join(str(exc).split())
    if len(detail) > 200:
        detail = detail[:200] + "..."
    return (f"environment failure ({what}){f' at {where}' if where else ''}: {detail}; the input is fine: "
            "free space or restore access, then run the same command again")
