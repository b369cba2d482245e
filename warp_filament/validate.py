"""Input validation shared by every entry point: the scene, ``engine.simulate``, sweeps, maps and the CLI.

Each rule lives here once, and every door calls it: ``Scene`` (``scene.validate``), the per-run arrays
and keywords of ``engine.simulate`` (``simulate_args``), the sweep and map tables (``integer``,
``number``, ``axis_values``), the output locations (``output_file``, ``output_dir``), the disk and
memory estimates (``check_disk``, ``check_memory``) and the input files (``read_toml``,
``input_store``).  A violation raises ``SceneError`` (a ``ValueError``) whose one-line message starts
with the field's TOML key (``drive.bu``, ``sweep.axes.a``, ``map.p_min``) or, for arguments that have
no TOML key, with the keyword (``simulate: x1``) or the path; the CLI prints it and exits with status 2
before it has written anything.

Conventions:
* Integers are integers: an int, a numpy integer or a whole float (``30.0``, ``1e3``) is accepted and
  converted to a Python int; a fractional float, a bool or a string is refused.
* Numbers are finite reals (no bool, no string, no NaN/Inf) unless a rule says otherwise.
* Sizes have a ceiling: counts that index device arrays must stay below 2**31, and a run, sweep or map
  whose records do not fit the host memory, the device memory (one run at a time) or the disk is refused
  with a message that says what would fit, before anything is allocated.
"""
from __future__ import annotations

import math
import os
import shutil
import tomllib
from pathlib import Path

import numpy as np

from .drive import max_displacement
from .effects import SOLVERS, refusal  # noqa: F401  (SOLVERS: the scene's names)
from .schemes import PREDICTOR_EXTRA, SCHEMES


class SceneError(ValueError):
    """A scene field (or another input) is missing, unknown or out of range; the message names it."""


MAX_INDEX = 2**31 - 1          # device indices are 32-bit
MAX_STEPS = 10**7              # uniform steps: the scheme tables are built on the host, step by step
MAX_AXIS = 10**6               # values on one sweep axis
MAX_POINTS = 10**6             # points of a sweep (product of the axes; each is checked as a scene)
MAX_SEGMENTS = 100_000
SCHEME_NAMES = tuple(sorted(SCHEMES))
PRECISIONS = ("float64", "float32", "mixed")   # mixed: float64 through the singular start, float32 after
NEWTON_TESTS = ("update", "rate", "carried")   # Newton acceptance: last correction, contraction-rate estimate
                                               # (from the 2nd iteration; carried: from the 1st, the last step's rate)
ENDS = ("driven", "free")
KEEP = ("all", "final")          # output.keep: every record, or the last one only (classes from all)


# ---------------------------------------------------------------- scalars

def _is_real(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))


def number(key: str, value, *, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False,
           integer: bool = False):
    """Check one number and return it converted (int when ``integer``, else float).

    Refuses non-numbers (bool, str, list, None), NaN/Inf, fractional values where an integer is
    required, and values outside [lo, hi] (open ends with lo_open / hi_open).  The message names
    ``key``."""
    if not _is_real(value):
        raise SceneError(f"{key} must be {'an integer' if integer else 'a number'}, got {value!r}")
    if not math.isfinite(value):
        raise SceneError(f"{key} must be finite, got {value!r}")
    if integer:
        if float(value) != math.floor(value):
            raise SceneError(f"{key} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise SceneError(f"{key} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and (value >= hi if hi_open else value > hi):
        raise SceneError(f"{key} must be {'<' if hi_open else '<='} {hi}, got {value!r}")
    return value


def integer(key: str, value, *, lo=None, hi=MAX_INDEX):
    """``number(..., integer=True)`` with the 32-bit ceiling by default."""
    return number(key, value, lo=lo, hi=hi, integer=True)


def choice(key: str, value, options) -> str:
    """A string among ``options``."""
    if not isinstance(value, str) or value not in options:
        raise SceneError(f"{key} must be one of {', '.join(repr(o) for o in options)}, got {value!r}")
    return value


def flag(key: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise SceneError(f"{key} must be true or false, got {value!r}")
    return bool(value)


# ---------------------------------------------------------------- rules shared by scene and engine

def effect_rules(*, scheme: str, solver: str, on: dict, scene=None) -> None:
    """Which effects need which scheme or solver: the rules of the effects registry
    (``effects.refusal``), SceneError with the first one broken.  on: switch -> bool (the effects
    turned on); scene: names the scene keys in the message (None: an engine call)."""
    msg = refusal(scheme=scheme, solver=solver, on=on, scene=scene)
    if msg is not None:
        raise SceneError(msg)


def grid_rules(*, steps, growth_m, first_step, n_times, log_times, steps_key: str = "integrator.uniform_steps"):
    """Grid and record counts (shared): steps in [growth_m + 2, MAX_STEPS], growth_m in [1, 4096],
    first_step in (0, 1/steps) or None, output.times >= 2 with steps a multiple of times - 1,
    0 <= log_times <= 100000.  Returns (steps, growth_m, first_step, n_times, log_times) converted."""
    n_times = integer("output.times", n_times, lo=2)
    steps = integer(steps_key, steps, lo=1, hi=MAX_STEPS)
    growth_m = integer("integrator.growth_m", growth_m, lo=1, hi=4096)
    if steps < growth_m + 2:
        raise SceneError(f"{steps_key} must be >= growth_m + 2 = {growth_m + 2}, got {steps}")
    if first_step is not None:
        first_step = number("integrator.first_step", first_step, lo=0.0, lo_open=True)
        if first_step >= 1.0 / steps:
            raise SceneError(f"integrator.first_step must be < 1/steps = {1.0 / steps:g}, got {first_step}")
    if steps % (n_times - 1):
        raise SceneError(f"{steps_key} ({steps}) must be a multiple of output.times - 1 "
                         f"({n_times - 1}) so that record times are grid points")
    log_times = integer("output.log_times", log_times, lo=0, hi=100000)
    return steps, growth_m, first_step, n_times, log_times


TABLE_TINY = 1e-280     # smallest h^P kept for the scheme tables' Lagrange weights (float64 limit 2.2e-308)


def table_floor(scheme: str, predictor_extra: int | None = None) -> float:
    """Smallest first step (units of t_final) whose grid and scheme tables stay finite in float64:
    the BDF derivative weights scale like 1 / h^k (k + 1 nodes) and the predictor's like 1 / h^(p - 1)
    (p = order + predictor_extra points), so h^P must stay above TABLE_TINY for P = max(k, p - 1).
    Measured on the 2000-step grid: tables finite down to 1e-100 (bdf3), 1e-160 (bdf2), 1e-300 (bdf1)."""
    k = SCHEMES[scheme].order
    extra = PREDICTOR_EXTRA if predictor_extra is None else int(predictor_extra)
    power = max(k, k + extra - 1, 1)
    return TABLE_TINY ** (1.0 / power)


def first_step_floor_rule(first: float, *, scheme: str, predictor_extra=None, key: str = "integrator.first_step",
                          why: str = "") -> None:
    """Refuse a first step below ``table_floor`` (SceneError naming ``key``; ``why``: how it was
    derived, e.g. from initial.noise_variance)."""
    floor = table_floor(scheme, predictor_extra)
    if first < floor:
        raise SceneError(f"{key}{why}: the first step {first:.3g} (units of t_final) is below {floor:.3g}, where "
                         f"the {scheme} scheme tables overflow float64 (every run would be flagged singular)")


def reach_rule(bu, t_final, protocol, protocol_time, where: str = "") -> None:
    """Bu * t_final * max D < 1: beyond it the ends are one length apart on the other side and no
    inextensible filament can follow the drive.  bu, t_final: scalars or (runs,) arrays."""
    reach = np.asarray(bu, dtype=np.float64) * np.asarray(t_final, dtype=np.float64) * \
        max_displacement(protocol, protocol_time)
    bad = np.flatnonzero(np.atleast_1d(reach) >= 1.0)
    if bad.size:
        i = int(bad[0])
        r = float(np.atleast_1d(reach)[i])
        tf = float(np.broadcast_to(np.asarray(t_final, dtype=np.float64), np.atleast_1d(reach).shape)[i])
        run = f" (run {i})" if np.ndim(reach) else ""
        raise SceneError(f"drive.t_final: Bu * t_final * max D must be < 1, got {r:g} (t_final = {tf:g}){run}{where}: "
                         "at that point the ends are one length apart on the other side and the filament "
                         "cannot follow")


# ---------------------------------------------------------------- sizes: memory and disk

def record_count(n_times: int, log_times: int) -> int:
    """Upper bound of the records per run (uniform records plus the log-spaced extras)."""
    return int(n_times) + int(log_times)


def host_bytes(runs: int, n: int, n_records: int, steps: int, dimension: int = 2) -> int:
    """Host memory a batch needs (bytes, estimate): the records three times over (device copy,
    float64 conversion, concatenation): 2D q, forces and t, plus their nodes (2 (N+1) per record,
    once); 3D every record of ``record_width`` and t, plus the 3D classification's working memory
    (``classify3d_bytes``); the initial states, the grid tables.  The 3D estimate is checked against
    tracemalloc's peak of a run and its store in tests/test_3d_doors.py."""
    tables = 20 * (steps + 256) * 8
    if dimension == 3:
        return 3 * runs * n_records * (record_width(n, 3) + 1) * 8 + 4 * runs * (4 * n + 8) * 8 + tables \
            + classify3d_bytes(runs, n)
    records = runs * n_records * (n + 2 + 4 + 1) * 8
    return 3 * records + runs * n_records * 2 * (n + 1) * 8 + 4 * runs * (n + 8) * 8 + tables


def classify3d_bytes(runs: int, n: int) -> int:
    """Host working memory of the 3D final-shape classes (``topology.classify``, bytes, estimate): the
    link-pair values of the closed diagrams (N_CLOSURES closures of N+3 nodes per run, ~ M^2 / 2 pairs
    each), at most ``topology.BLOCK`` at a time, about 128 bytes each (the pair arrays of one block),
    plus the closed polygons and their rotated copies (eight (runs x closures, N+3, 3) float64 arrays).
    Measured (tracemalloc peak of random-walk chains): 0.44-0.97 of this for 8-1024 runs at N = 16-100."""
    if runs <= 0:
        return 0
    from .topology import BLOCK, N_CLOSURES

    m = n + 3
    pairs = min(runs * N_CLOSURES * (m * m // 2), BLOCK)
    return 128 * pairs + 8 * runs * N_CLOSURES * m * 3 * 8


def store_bytes(runs: int, n: int, n_records: int, steps: int = 0, forces: bool = True, dimension: int = 2) -> int:
    """Bytes of a run store on disk (estimate from the array sizes, uncompressed): 2D q (N+2), nodes
    (2 (N+1)) and forces (4) per record, the initial q; 3D quaternions (4N), nodes (3 (N+1)), frames_d1
    (3N) and forces (6) per record (``record_width``), the initial quaternions (4N); per run status,
    message, class and features (80 bytes), the grid, and 256 KiB of metadata (scene, checksums,
    dimension scales).  Checked against written stores in tests/test_3d_doors.py."""
    if dimension == 3:
        rec = record_width(n, 3) - (0 if forces else 6)
        return runs * n_records * rec * 8 + runs * 4 * n * 8 + runs * 80 + (steps + 256) * 8 + 256 * 1024
    return runs * n_records * (n + 2 + 2 * (n + 1) + (4 if forces else 0)) * 8 + runs * (n + 2 + 4) * 8 + runs * 80 \
        + (steps + 256) * 8 + 256 * 1024


def record_width(n: int, dimension: int = 2) -> int:
    """Numbers per run and record in a store: 2D q (N+2), forces (4), nodes (2 (N+1)); 3D
    quaternions (4N), nodes (3 (N+1)), frames_d1 (3N), forces (6)."""
    return n + 2 + 4 + 2 * (n + 1) if dimension == 2 else 4 * n + 3 * (n + 1) + 3 * n + 6


def sweep_bytes(runs: int, n: int, n_records: int, dimension: int = 2) -> int:
    """Bytes of a sweep on disk: the batch files plus the merged store (records of
    ``record_width``, class, features)."""
    one = runs * n_records * record_width(n, dimension) * 8 + runs * 24
    return 2 * one + runs * 40 * 8 + 1024 * 1024


def available_host_memory() -> int:
    """MemAvailable of /proc/meminfo (bytes); 8 GiB when it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 8 << 30


def _gb(b) -> str:
    return f"{b / 1e9:.3g} GB" if b >= 1e8 else f"{b / 1e6:.3g} MB"


def check_memory(runs: int, n: int, n_records: int, steps: int, *, precision: str = "float64",
                 solver: str = "chain", contact: bool = False, device: str | None = "cpu",
                 device_budget: int | None = None, runs_key: str = "ensemble.runs",
                 host_budget: int | None = None, dimension: int = 2, held: bool = False,
                 solve32: bool = False) -> None:
    """Refuse a batch whose records do not fit 80 % of the available host memory, or whose single
    run (plus the grid tables) does not fit the device budget (a larger batch is split into
    sub-batches by the engine).  The message says how many runs would fit.  dimension 3: the host
    estimate of ``host_bytes`` and the device bytes of ``engine3d.bytes_per_run3d`` (held: twist_bc
    'held', which keeps per-link end moments; solve32: the float32 factors besides)."""
    if host_budget is None:
        host_budget = int(0.8 * available_host_memory())
    need = host_bytes(runs, n, n_records, steps, dimension)
    tables = host_bytes(0, n, n_records, steps, dimension)
    if tables > host_budget:
        raise SceneError(f"integrator.uniform_steps = {steps}: the grid tables need ~{_gb(tables)} of host memory, "
                         f"{_gb(host_budget)} are usable here")
    if need > host_budget:
        per = max(1, host_bytes(1, n, n_records, 0, dimension) - host_bytes(0, n, n_records, 0, dimension))
        fits = max(0, (host_budget - host_bytes(0, n, n_records, steps, dimension)) // per)
        if dimension == 3:            # not linear in runs (the classification works in blocks): bisect
            lo, hi = 0, runs
            while lo < hi:
                mid = (lo + hi + 1) // 2
                lo, hi = (mid, hi) if host_bytes(mid, n, n_records, steps, 3) <= host_budget else (lo, mid - 1)
            fits = lo
        raise SceneError(f"{runs_key} = {runs}: the records of {runs} runs x {n_records} records x N = {n} need "
                         f"~{_gb(need)} of host memory, {_gb(host_budget)} are usable here: at most {fits} runs "
                         "fit (use fewer runs, fewer output.times or steps, or split the ensemble)")
    if device_budget is None:
        return
    word = 4 if precision == "float32" else 8
    tables = 20 * (steps + 256) * word
    if dimension == 3:
        from .engine3d import bytes_per_run3d

        one = bytes_per_run3d(n, n_records, precision, "dense" if solver == "dense" else "chain", held, solve32)
    else:
        from .engine import bytes_per_run

        one = bytes_per_run(n, n_records, precision, solver, contact)
    if one + tables > device_budget:
        raise SceneError(f"integrator.uniform_steps = {steps}: one run ({_gb(one)}) and the grid tables ({_gb(tables)}) "
                         f"need more than the {_gb(device_budget)} of memory usable on {device}: use fewer steps, "
                         "records or segments")


def check_disk(path, nbytes: int, what: str = "--out") -> None:
    """Refuse when the file system of ``path`` (or its nearest existing parent) has less free space
    than ``nbytes`` plus 5 %."""
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        free = shutil.disk_usage(p if p.is_dir() else p.parent).free
    except OSError:
        return
    if nbytes * 1.05 > free:
        raise SceneError(f"{what} {path}: the store needs ~{_gb(nbytes)} and the disk has {_gb(free)} free")


# ---------------------------------------------------------------- paths

def _probe_writable(folder: Path, what: str, path) -> None:
    try:
        fd = os.open(folder / f".wf_probe_{os.getpid()}", os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except OSError as e:
        raise SceneError(f"{what} {path}: cannot write in {folder}: {e.strerror}") from None
    os.close(fd)
    os.unlink(folder / f".wf_probe_{os.getpid()}")


OUTPUT_KINDS = {"hdf5": "an HDF5 store", "png": "a PNG image", "json": "a JSON file"}
_SIGNATURES = {"hdf5": b"\x89HDF\r\n\x1a\n", "png": b"\x89PNG\r\n\x1a\n"}


def output_kind(path) -> str:
    """The kind of output a path names by its suffix: 'png', 'json', else 'hdf5'."""
    suffix = Path(str(path)).suffix.lower()
    return {".png": "png", ".json": "json"}.get(suffix, "hdf5")


def _is_kind(p: Path, kind: str) -> bool:
    """Whether the regular file ``p`` holds output of ``kind`` (OUTPUT_KINDS): its signature (HDF5 at
    offset 0, 512, 1024, ...: a user block; a truncated store, a prefix of it, counts), or for JSON a
    first character '{' or '['.  An empty file counts as any kind (nothing is lost)."""
    with open(p, "rb") as f:
        head = f.read(4096)
    if not head:
        return True
    if kind == "json":
        return head.lstrip()[:1] in (b"{", b"[", b"")
    sig = _SIGNATURES[kind]
    offsets = [0] + ([512 * 2 ** k for k in range(12)] if kind == "hdf5" else [])
    for off in offsets:
        if off == 0 and sig.startswith(head[:len(sig)]):
            return True
        if off and p.stat().st_size >= off + len(sig):
            with open(p, "rb") as f:
                f.seek(off)
                if f.read(len(sig)) == sig:
                    return True
    return False


def replaceable(p: Path, kind: str, what: str = "--out") -> None:
    """Refuse (SceneError) to replace ``p`` unless it is a regular file holding output of ``kind``:
    never a device, a FIFO, a socket, or another kind of file."""
    import stat

    try:
        mode = os.stat(p).st_mode
    except OSError as e:
        raise SceneError(f"{what} {p}: cannot inspect it: {e.strerror}") from None
    if not stat.S_ISREG(mode):
        sort = ("a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode)
                else "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise SceneError(f"{what} {p} is {sort}; --overwrite replaces only a regular file holding "
                         f"{OUTPUT_KINDS[kind]}")
    try:
        ok = _is_kind(p, kind)
    except OSError as e:
        raise SceneError(f"{what} {p}: cannot read it: {e.strerror}") from None
    if not ok:
        raise SceneError(f"{what} {p} exists and is not {OUTPUT_KINDS[kind]}; --overwrite replaces only "
                         f"{OUTPUT_KINDS[kind]} (remove the file or choose another path)")


def output_file(path, *, overwrite: bool = False, what: str = "--out", kind: str | None = None) -> Path:
    """An output file: not a directory (nor a path ending with a slash, which names one), its parent
    an existing writable directory, and not an existing file unless ``overwrite`` (FileExistsError,
    exit 2 in the CLI); with overwrite an existing path must be a regular file holding output of
    ``kind`` (``replaceable``; default from the suffix, ``output_kind``).  Writes nothing (a probe
    file is created in the parent and removed)."""
    if path is None or str(path) == "":
        raise SceneError(f"{what}: give a file path")
    if str(path).endswith(("/", os.sep)):
        raise SceneError(f"{what} {path} ends with a slash, so it names a folder; give a file path")
    p = Path(path)
    if p.is_dir():
        raise SceneError(f"{what} {path} is a directory; give a file path")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise SceneError(f"{what} {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise SceneError(f"{what} {path}: {parent} is not a folder")
    if os.path.lexists(p) and not overwrite:
        damage = None
        if p.suffix in (".h5", ".hdf5") and p.is_file():
            from .store import verify
            damage = verify(p, require=False)
        raise FileExistsError(f"{path} exists{f' (and is damaged: {damage})' if damage else ''}; pass --overwrite "
                              "(overwrite=True) to replace it")
    if os.path.lexists(p):
        replaceable(p, kind or output_kind(p), what)
    _probe_writable(parent, what, path)
    return p


def output_dir(path, *, what: str = "--out") -> Path:
    """An output folder: an existing writable directory, or a path whose nearest existing ancestor is a
    writable directory (the folders are created when the computation starts).  Writes nothing."""
    if path is None or str(path) == "":
        raise SceneError(f"{what}: give a folder path")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SceneError(f"{what} {path} exists and is not a folder")
    q = p
    while not q.exists():
        if q == q.parent:
            break
        q = q.parent
    if q.exists() and not q.is_dir():
        raise SceneError(f"{what} {path}: {q} is not a folder")
    _probe_writable(q, what, path)
    return p


def input_file(path, what: str) -> Path:
    """An existing regular file (not a folder)."""
    p = Path(path)
    if not p.exists():
        raise SceneError(f"{what} {path}: no such file")
    if p.is_dir():
        raise SceneError(f"{what} {path} is a directory, not a file")
    return p


def read_toml(path, what: str = "scene") -> dict:
    """Parse a TOML file; a missing file, a folder, unreadable bytes or invalid TOML is a SceneError
    naming the path."""
    p = input_file(path, what)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"{what} {path}: not a UTF-8 text file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise SceneError(f"{what} {path}: cannot read: {e.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    no_dates(data, path)
    return data


def no_dates(value, path, key: str = "") -> None:
    """Refuse a TOML date, time or date-time anywhere in a parsed file (no field takes one); the
    message names the key (``map.bu[1]``)."""
    import datetime

    if isinstance(value, (datetime.date, datetime.time)):
        raise SceneError(f"{key or 'a value'} in {path}: a TOML date or time ({value.isoformat()}) where a "
                         "number, string or table is expected")
    if isinstance(value, dict):
        for k, v in value.items():
            no_dates(v, path, f"{key}.{k}" if key else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            no_dates(v, path, f"{key}[{i}]")


def input_store(path, what: str = "store", need=()) -> Path:
    """An existing regular HDF5 file (not a FIFO or device: HDF5 would block on it) that holds the
    datasets or groups ``need``."""
    import h5py

    p = input_file(path, what)
    if not p.is_file():
        raise SceneError(f"{what} {path} is not a regular file (a FIFO or a device?); give an HDF5 store")
    try:
        ok = h5py.is_hdf5(p)
    except OSError as e:
        raise SceneError(f"{what} {path}: cannot read: {e}") from None
    if not ok:
        raise SceneError(f"{what} {path} is not an HDF5 file")
    try:
        with h5py.File(p, "r") as f:
            missing = [k for k in need if k not in f]
    except OSError as e:
        raise SceneError(f"{what} {path}: cannot open it as HDF5 (damaged or truncated?): {e}") from None
    if missing:
        raise SceneError(f"{what} {path} has no {', '.join('/' + k for k in missing)}")
    return p


# ---------------------------------------------------------------- preflight of a run

def preflight_run(scene, out=None, *, overwrite: bool = False, device: str | None = None, states=None) -> dict:
    """Everything a run is checked for before it computes: ``scene`` is a Scene (validated when built);
    ``states`` (theta0 (runs, N), x1 (runs, 2); 3D: p0 (runs, N, 4), x1 (runs, 3)) match it; the device
    name is valid; the records fit the host memory and one run the device (``check_memory``, with the
    3D estimates for filament.dimension = 3); ``out`` (when given) is a writable file path
    (``output_file``) on a disk with room for the store (``check_disk`` of ``store_bytes``, the 3D
    layout for a 3D scene).  Returns the estimates (runs, steps, records, store_bytes, host_bytes,
    device)."""
    from .scene import Scene

    if not isinstance(scene, Scene):
        raise SceneError(f"scene must be a warp_filament.Scene, got {type(scene).__name__}")
    if out is not None:
        output_file(out, overwrite=overwrite)
    if device is not None and not isinstance(device, str):
        raise SceneError(f"--device must be 'cpu' or 'cuda[:i]', got {device!r}")
    from .engine import memory_budget, pick_device

    dev = pick_device(device)
    n, runs = scene.n_segments, scene.runs
    dim = getattr(scene, "dimension", 2)
    n_rec = record_count(scene.output_times, scene.output_log_times)
    check_memory(runs, n, n_rec, scene.n_steps, precision=scene.precision, solver=scene.solver,
                 contact=scene.contact is not None, device=dev, device_budget=memory_budget(dev), dimension=dim,
                 held=dim == 3 and scene.twist_bc == "held")
    size = store_bytes(runs, n, n_rec, scene.n_steps, scene.output_forces, dimension=dim)
    if out is not None:
        check_disk(out, size)
    if states is not None:
        try:
            start, x1 = states
        except (TypeError, ValueError):
            raise SceneError("states must be (p0, x1)" if dim == 3 else "states must be (theta0, x1)") from None
        if dim == 3:
            array("states: p0", start, (runs, n, 4))
            array("states: x1", x1, (runs, 3))
        else:
            array("states: theta0", start, (runs, n))
            array("states: x1", x1, (runs, 2))
    return dict(runs=runs, steps=scene.n_steps, records=n_rec, store_bytes=size,
                host_bytes=host_bytes(runs, n, n_rec, scene.n_steps, dim), device=dev)


# the engine's door (arrays and typed options), re-exported: validate.simulate_args is its name
from .engine_args import _short, array, default_newton_test, per_run, simulate_args  # noqa: E402,F401
