"""Provenance of a store: what made it, where, when and how.  ``write(h5obj, devices)`` is called by
every writer (run and rerun stores, 2D and 3D: ``store.write_run_info``; the merged sweep store:
``sweep.assemble``), so that they all carry the same root attributes:

* ``warp_filament_version``: the package version, from the installed metadata when that metadata
  is of the imported code (else the module's ``__version__``: a checkout on PYTHONPATH);
* ``git_commit``, ``git_dirty`` (0/1, tracked files modified): when the package is imported from
  a git checkout (absent otherwise);
* ``created_utc`` (ISO 8601, seconds), ``command_line`` (the CLI's argv, else ``sys.argv``),
  ``overrides`` (JSON list of the ``--set`` items, when any), ``host``;
* ``device_name`` (JSON {device: name}: the GPU model, or the CPU model for ``cpu``),
  ``warp_version``, ``cuda_toolkit_version`` (Warp's build) and ``cuda_driver_version`` (where a
  CUDA driver is present).
"""
from __future__ import annotations

import datetime
import json
import platform
import shlex
import socket
import subprocess
import sys
from pathlib import Path

_CONTEXT = {"argv": None, "overrides": ()}
PACKAGE_DIR = Path(__file__).resolve().parent


def set_command(argv, overrides=()) -> None:
    """Record the command line (a list of words) and its ``--set`` items for the stores it writes."""
    _CONTEXT["argv"] = list(argv)
    _CONTEXT["overrides"] = tuple(overrides)


def _this_tree(dist) -> bool:
    """Whether the installed distribution ``dist`` is the code imported here (an editable install
    of this checkout, or a regular install whose files hold this module)."""
    try:
        url = json.loads(dist.read_text("direct_url.json") or "{}")
    except (ValueError, OSError):
        url = {}
    if url.get("dir_info", {}).get("editable") and url.get("url", "").startswith("file://"):
        return Path(url["url"][7:]).resolve() == PACKAGE_DIR.parent
    return Path(dist.locate_file("warp_filament/__init__.py")).resolve() == PACKAGE_DIR / "__init__.py"


def package_version() -> str:
    """The version of the imported package: its installed metadata, else the module's."""
    from importlib import metadata

    from . import __version__

    try:
        dist = metadata.distribution("warp_filament")
    except metadata.PackageNotFoundError:
        return __version__
    return dist.version if _this_tree(dist) else __version__


def git_state() -> dict:
    """{'git_commit': sha, 'git_dirty': 0|1} of the checkout the package is imported from, at the time
    of the call (two git commands); {} when it is not in one (or git is missing)."""
    root = PACKAGE_DIR.parent
    if not (root / ".git").exists():
        return {}

    def git(*args):
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    try:
        head = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return {}
    if head.returncode or dirty.returncode:
        return {}
    return {"git_commit": head.stdout.strip(), "git_dirty": int(bool(dirty.stdout.strip()))}


def cpu_name() -> str:
    """The CPU model (/proc/cpuinfo 'model name', else ``platform.processor()``, else 'CPU')."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "CPU"


def device_name(device: str) -> str:
    """The model of a Warp device: a CUDA device's name (e.g. 'NVIDIA H100 80GB HBM3'), the CPU's
    for 'cpu'."""
    if not str(device).startswith("cuda"):
        return cpu_name()
    import warp as wp

    try:
        return str(wp.get_device(device).name)
    except Exception:                      # a device of another host (a Dask worker's)
        return str(device)


def attributes(devices) -> dict:
    """The provenance attributes (module docstring) of a store made on ``devices``: Warp device names
    ('cpu', 'cuda:0'), or a dict {device: model name} of names already known (a sweep's batch files)."""
    import warp as wp

    argv = _CONTEXT["argv"] if _CONTEXT["argv"] is not None else sys.argv
    out = {"warp_filament_version": package_version(), **git_state(),
           "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "command_line": shlex.join(str(a) for a in argv), "host": socket.gethostname(),
           "device_name": json.dumps(devices if isinstance(devices, dict)
                                     else {str(d): device_name(d) for d in devices}),
           "warp_version": wp.config.version}
    if _CONTEXT["overrides"]:
        out["overrides"] = json.dumps(list(_CONTEXT["overrides"]))
    toolkit = wp.get_cuda_toolkit_version()
    if toolkit:
        out["cuda_toolkit_version"] = ".".join(str(x) for x in toolkit)
    driver = wp.get_cuda_driver_version() if wp.is_cuda_available() else None
    if driver:
        out["cuda_driver_version"] = ".".join(str(x) for x in driver)
    return out


def write(h, devices) -> None:
    """Write the provenance attributes onto the root of the open h5py file ``h``."""
    h.attrs.update(attributes([devices] if isinstance(devices, str) else devices))
