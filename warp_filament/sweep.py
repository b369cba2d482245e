"""Sweeps: one scene, axes over its parameters, many runs per point, run in device-sized batches.

A sweep file is a scene file (see ``scene``) plus a ``[sweep]`` table:

    [sweep]
    runs_per_point = 500          # runs at each parameter point
    batch_runs = 20000            # runs per kernel batch (GPU-sized; the CPU wants a few hundred)
    [sweep.axes]                  # any of bu, a, c, gamma, t_final; cartesian product
    bu = {log = [0.5, 1e4, 40]}   # or {lin = [lo, hi, n]} or a list [v1, v2, ...]
    a = [0.0]

Run j of every point starts from the same noise stream default_rng([seed, j]) as run j of the
scene (common random numbers across points).  Every batch is written to its own file
``DIR/batches/batch_NNNNN.h5`` (temporary name, then renamed), so a killed sweep loses at most
the batch in flight and resumes where it stopped; ``DIR/sweep.h5`` is merged batch by batch
(``merge``: from memory while the device computes the next batch, from the batch files on a resume)
under a temporary name, renamed once every batch is in it.  The sweep's definition is hashed into every file and a
resume with a different definition is refused; each batch file also records its batch index and
range of runs, and a resume recomputes one that does not prove it is that batch (``batches``).
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import socket
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import h5py
import numpy as np

from . import batches, merge, options, validate
from .atomic import clean_stale, writing
from .api import noise_seeds, run_params, simulate_kwargs
from .options import RunParams
from .engine import simulate
from .scene import Scene, SceneError, noise, scene_from_dict

MAX_AXIS, MAX_POINTS = validate.MAX_AXIS, validate.MAX_POINTS
AXES = {"bu": "bu", "a": "a", "c": "clamp", "gamma": "gamma", "t_final": "t_final"}


@dataclass
class Sweep:
    scene: Scene                       # base scene (its drive/clamp values are overridden by axes)
    axes: dict                         # axis name -> 1d array of values
    runs_per_point: int
    batch_runs: int
    definition: dict                   # the parsed file, for hashing and provenance

    @property
    def names(self) -> list[str]:
        return list(self.axes)

    @property
    def points(self) -> np.ndarray:
        """(P, n_axes) parameter values, the last axis varying fastest."""
        grids = [self.axes[k] for k in self.names]
        return np.array(list(itertools.product(*grids)), dtype=np.float64).reshape(-1, len(grids))

    @property
    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.definition, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def point_scene(self, p: np.ndarray) -> Scene:
        kw = {"runs": self.runs_per_point}
        for name, value in zip(self.names, p):
            kw[AXES[name]] = float(value)
        return replace(self.scene, **kw)          # validated again (Scene.__post_init__)

    @cached_property
    def point_scenes(self) -> list[Scene]:
        """The validated scene of every point (P,), built once: runs differ only by their noise."""
        return [self.point_scene(p) for p in self.points]


def _axis(name: str, spec) -> np.ndarray:
    """Values of one axis: a non-empty list of finite numbers, or {log|lin = [lo, hi, n]} with finite
    bounds (positive for log) and an integer count 1 <= n <= validate.MAX_AXIS (checked before the
    values are generated)."""
    where = f"sweep.axes.{name}"
    if isinstance(spec, list):
        if not spec:
            raise SceneError(f"{where}: needs at least one finite value")
        if len(spec) > MAX_AXIS:
            raise SceneError(f"{where}: {len(spec)} values; at most {MAX_AXIS} per axis")
        vals = np.array([validate.number(f"{where}[{i}]", v) for i, v in enumerate(spec)], dtype=float)
    elif isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("log", "lin"):
        kind, args = next(iter(spec.items()))
        if not (isinstance(args, list) and len(args) == 3):
            raise SceneError(f"{where}: {{{kind} = [lo, hi, n]}} needs two numbers and a count, got {args!r}")
        lo = validate.number(f"{where}.{kind}[0] (lo)", args[0])
        hi = validate.number(f"{where}.{kind}[1] (hi)", args[1])
        n = validate.number(f"{where}.{kind}[2] (count)", args[2], lo=1, hi=MAX_AXIS, integer=True)
        if kind == "log":
            if lo <= 0 or hi <= 0:
                raise SceneError(f"{where}: log range needs positive bounds, got {lo}, {hi}")
            vals = np.geomspace(lo, hi, n)
        else:
            vals = np.linspace(lo, hi, n)
    else:
        raise SceneError(f"{where}: give a list of values or {{log = [lo, hi, n]}} / {{lin = [lo, hi, n]}}, "
                         f"got {validate._short(spec)}")
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise SceneError(f"{where}: needs at least one finite value")
    return vals


def sweep_from_dict(d: dict) -> Sweep:
    """Build and check a sweep: the scene tables (``scene_from_dict``), the [sweep] keys (integers
    runs_per_point, batch_runs >= 1; whole floats accepted), the axes (``_axis``), the sizes (points
    <= validate.MAX_POINTS, runs < 2**31, the merged records fit the host memory: checked before any
    point is built), and every point as a valid scene."""
    if not isinstance(d, dict):
        raise SceneError("a sweep file must be a TOML table")
    d = dict(d)
    sw = d.pop("sweep", None)
    if not isinstance(sw, dict):
        raise SceneError("a sweep file needs a [sweep] table")
    allowed = {"runs_per_point", "batch_runs", "axes"}
    for k in sw:
        if k not in allowed:
            raise SceneError(f"unknown key sweep.{k}; allowed: {', '.join(sorted(allowed))}")
    axes_spec = sw.get("axes", {})
    if not isinstance(axes_spec, dict) or not axes_spec:
        raise SceneError("sweep.axes: give at least one axis (bu, a, c, gamma, t_final)")
    axes = {}
    for name, spec in axes_spec.items():
        if name not in AXES:
            raise SceneError(f"unknown axis sweep.axes.{name}; allowed: {', '.join(AXES)}")
        axes[name] = _axis(name, spec)
    if "c" in axes and "clamp" not in d:
        d["clamp"] = {"c": float(axes["c"][0])}
    d.setdefault("drive", {})
    if "bu" in axes:
        d["drive"] = {**d["drive"], "bu": float(axes["bu"][0])}
    base = scene_from_dict(d)
    rpp = validate.integer("sweep.runs_per_point", sw.get("runs_per_point", base.runs), lo=1)
    bat = validate.integer("sweep.batch_runs", sw.get("batch_runs", 20000), lo=1)
    if base.initial_file is not None:
        raise SceneError("initial.file is not supported in sweeps (each point draws the scene's noise)")
    n_points = math.prod(len(v) for v in axes.values())
    if n_points > MAX_POINTS:
        raise SceneError(f"sweep.axes: {n_points} points (the product of the axis lengths); at most {MAX_POINTS}")
    if n_points * rpp > validate.MAX_INDEX:
        raise SceneError(f"sweep.runs_per_point = {rpp}: {n_points} points x {rpp} runs = {n_points * rpp} runs; "
                         f"at most {validate.MAX_INDEX}")
    validate.check_memory(n_points * rpp, base.n_segments, base.output_times, 0, dimension=base.dimension,
                          runs_key=f"sweep.runs_per_point ({n_points} points x {rpp} runs)")
    validate.check_memory(min(bat, n_points * rpp), base.n_segments, base.output_times, base.n_steps,
                          dimension=base.dimension,
                          runs_key="sweep.batch_runs")
    sweep = Sweep(base, axes, rpp, bat, definition={"scene": {k: v for k, v in d.items()}, "sweep": sw})
    sweep.point_scenes              # every point must be a valid scene
    return sweep


def load_sweep(path, overrides=()) -> Sweep:
    """Read and check a sweep file (``validate.read_toml``, ``sweep_from_dict``); overrides:
    ``key=value`` items set before the check (``overrides.apply``)."""
    from .overrides import apply

    return sweep_from_dict(apply(validate.read_toml(path, "sweep"), overrides))


def preflight_sweep(sweep: Sweep, out_dir, *, device=None) -> dict:
    """Before a sweep computes: ``out_dir`` is (or can be made) a writable folder, the disk has room
    for the batch files and the merged store, the device name is valid and one batch fits the host
    memory and one run the device.  Writes nothing.  Returns the estimates (runs, disk_bytes)."""
    from .engine import memory_budget, pick_device

    validate.output_dir(out_dir)
    dev = pick_device(device)
    runs = len(sweep.points) * sweep.runs_per_point
    base = sweep.scene
    validate.check_memory(min(sweep.batch_runs, runs), base.n_segments, base.output_times, base.n_steps,
                          dimension=base.dimension,
                          precision=base.precision, solver=base.solver, contact=base.contact is not None,
                          device=dev, device_budget=memory_budget(dev), runs_key="sweep.batch_runs")
    need = validate.sweep_bytes(runs, base.n_segments, base.output_times, base.dimension)
    batches.foreign(out_dir, sweep)                # what the real command refuses, --check refuses too
    if os.path.lexists(Path(out_dir) / "sweep.h5"):  # replaced at the end: only if it is an HDF5 store
        validate.replaceable(Path(out_dir) / "sweep.h5", "hdf5")
    done = Path(out_dir) / "batches"
    if done.is_dir():
        need -= sum(f.stat().st_size for f in done.glob("batch_*.h5"))
    validate.check_disk(out_dir, max(need, 0))
    return {"runs": runs, "disk_bytes": validate.sweep_bytes(runs, base.n_segments, base.output_times, base.dimension)}


def _batches(sweep: Sweep):
    """Yield (batch index, point index array, run index array) over the flattened (point, run) pairs."""
    total = len(sweep.points) * sweep.runs_per_point
    for b in range(-(-total // sweep.batch_runs)):
        yield (b, *_batch_pairs(sweep, b))


def _first_step(sweep: Sweep) -> float:
    """One first step for the whole sweep (so results do not depend on batching)."""
    from .api import first_step

    if sweep.scene.first_step is not None:
        return sweep.scene.first_step
    return min(first_step(s) for s in sweep.point_scenes)


_PLANS: dict = {}


def _sweep_plan(sweep: Sweep) -> tuple[float, np.ndarray, dict]:
    """(first step in units of t_final, per-point parameters (P, 5) of ``api.run_params``, the
    ``engine.simulate`` keywords shared by every point): the one grid and engine call of the whole
    sweep, a function of its definition only (cached per process by the definition's digest)."""
    if sweep.digest not in _PLANS:
        scenes = sweep.point_scenes
        fs = _first_step(sweep)
        steps = max(s.n_steps for s in scenes)                   # one grid for the whole sweep
        params = np.array([run_params(s) for s in scenes], dtype=np.float64)
        _PLANS[sweep.digest] = (fs, params, simulate_kwargs(scenes[0], first_step=fs, steps=steps))
    return _PLANS[sweep.digest]


def _batch_pairs(sweep: Sweep, b: int) -> tuple[np.ndarray, np.ndarray]:
    """(point index, run index) arrays of batch ``b`` (flattened pairs b * batch_runs onwards)."""
    total = len(sweep.points) * sweep.runs_per_point
    if not (isinstance(b, (int, np.integer)) and 0 <= b * sweep.batch_runs < total):
        raise ValueError(f"batch index {b!r} is outside the sweep's {-(-total // sweep.batch_runs)} batches")
    flat = np.arange(b * sweep.batch_runs, min((b + 1) * sweep.batch_runs, total))
    return flat // sweep.runs_per_point, flat % sweep.runs_per_point


_STARTS: dict = {}


def _starts(sweep: Sweep, runs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(segment angles (len(runs), N) at t = 0, Brownian seeds (len(runs),)) of the run indices
    ``runs`` (``scene.noise``, ``api.noise_seeds``): the same for every point, so kept for the next
    batch (batches of whole points draw the same run indices)."""
    key = (sweep.digest, runs.tobytes())
    hit = _STARTS.get(key)
    if hit is None:                        # one entry: the last batch's (safe for threads of one worker)
        hit = (np.cumsum(noise(sweep.scene, runs), axis=1), noise_seeds(sweep.scene, runs))
        _STARTS.clear()
        _STARTS[key] = hit
    return hit


def compute_batch(sweep: Sweep, b: int, *, device: str | None = None):
    """Integrate batch ``b``: returns (point index (n,), run index (n,), engine.BatchResult, or
    engine3d.BatchResult3D for a 3D scene).
    Per-run parameters come from the point table of ``_sweep_plan`` by indexing, the noise of the
    batch's distinct run indices (run j: the scene's noise of run j); the engine call is
    ``api.simulate_kwargs`` of the point scene (the same as ``api.run``), 2D with output.keep as
    ``SaveAt.keep`` (with "final" only the last record and the settle state come to the host)."""
    pi, ri = _batch_pairs(sweep, b)
    _, params, kwargs = _sweep_plan(sweep)
    base = sweep.scene
    runs, inv = np.unique(ri, return_inverse=True)
    if base.dimension == 3:                                    # engine3d.simulate3d, its own states
        from .engine3d import simulate3d
        from .scene import initial_states3d

        p0, _ = initial_states3d(base, runs)
        r = simulate3d(p0[inv], np.zeros((len(pi), 3)), RunParams(*params[pi].T), **options.split(**kwargs),
                       device=device)
        return pi, ri, r
    theta0, seeds = _starts(sweep, runs)
    r = simulate(theta0[inv], np.zeros((len(pi), 2)), params=RunParams(*params[pi].T, seeds=seeds[inv]),
                 **options.split(**kwargs, keep=base.output_keep), device=device)    # "final": what the files keep
    return pi, ri, r


def batch_records(sweep: Sweep) -> int | None:
    """Records a batch file keeps: all (None) with output.keep = "all"; with "final" the last one
    (the merged store keeps it; the classes need the settle state too, which a batch file holds
    apart: /settle_q, 3D /settle_nodes)."""
    return None if sweep.scene.output_keep == "all" else 1


def _write_batch(f: Path, pi, ri, r, digest: str, *, records: int | None = None, proof: dict | None = None) -> Path:
    """One batch file: /point, /run (n,), /tau (the grid times of the result's records), /q (n,
    times, N+2), /forces (n, times, 4) of the last ``records`` records (None: all), /settle_q (n, N+2) (3D:
    /settle_nodes (n, N+1, 3)) the state at the settle time (attribute 'tau', ``classify.SETTLE_TAU``),
    /status, /newton_max (n,) (``merge.content``),
    each with its checksum, written to a temporary name unique to this process (two processes that
    compute the same batch, a rerun after a presumed-dead worker, cannot mix their bytes), fsynced
    and renamed to f (``atomic.writing``).  Node positions are not kept here: the merge
    computes them from /q (``store.record_nodes``).  proof: the attributes that tie the file to its
    sweep and batch (``batches.proof``; a file without them is not trusted by a resume)."""
    return write_content(f, merge.content(pi, ri, r, records), digest, proof=proof)


def write_content(f: Path, c: dict, digest: str, *, proof: dict | None = None) -> Path:
    """Write the batch file ``f`` of the batch content ``c`` (``merge.content``; ``_write_batch``)."""
    from .store import SETTLE_DATASETS, add_checksums, checksum

    a, sums = c["attrs"], {}
    f.parent.mkdir(parents=True, exist_ok=True)
    with writing(f, fault="batch", clean=False) as tmp:        # a name unique to this process
        with h5py.File(tmp, "w") as h:
            for name, v in c.items():
                if name == "attrs":
                    continue
                v = np.asarray(v)
                h[name] = v
                if h[name].dtype == v.dtype and h[name].shape == v.shape:
                    sums[name] = checksum(v)                   # of what was written, not read back
                if name in SETTLE_DATASETS:
                    h[name].attrs["tau"] = a["settle_tau"]
            h.attrs.update({"sweep_digest": digest, "device": a["device"], "wall_s": a["wall_s"],
                            "steps_total": a["steps_total"], "host": socket.gethostname(),
                            "pid": os.getpid(), "device_name": a["device_name"], **(proof or {})})
            add_checksums(h, sums)
    return f


def batch_path(out_dir, b: int) -> Path:
    return Path(out_dir) / "batches" / f"batch_{b:05d}.h5"


def run_batch(sweep: Sweep, b: int, out_dir, *, device: str | None = None) -> Path:
    """Integrate batch ``b`` of the sweep and write ``out_dir/batches/batch_NNNNN.h5``
    (``compute_batch`` + ``_write_batch``).  Pure: the result depends on (sweep definition, b) only --
    not on the process, the other batches or the batch count -- so any worker may run it; returns
    the file's path."""
    pi, ri, r = compute_batch(sweep, b, device=device)
    return _write_batch(batch_path(out_dir, b), pi, ri, r, sweep.digest, records=batch_records(sweep),
                        proof=batches.proof(sweep, b))


def run_sweep(sweep: Sweep, out_dir, *, device: str | None = None, stream=None) -> Path:
    """Run (or resume) a sweep into out_dir; returns the path of the assembled store.

    Checked first (``preflight_sweep``).  On resume every batch file already there is verified
    (``store.verify``: it opens, and each dataset matches its checksum); a damaged one is reported by
    name on ``stream``, removed and computed again; leftover temporary files are removed.  Batches
    run one after another (``compute_batch``); while the device computes batch i+1, helper threads
    write batch i's file and merge it into DIR/sweep.h5 (``merge.Merged``; one batch's host work in
    flight), which is written under a temporary name and renamed once every batch is in it.
    ``cluster.run_sweep_distributed`` runs the batches on Dask workers."""
    stream = sys.stderr if stream is None else stream
    out = Path(out_dir)
    preflight_sweep(sweep, out, device=device)
    (out / "batches").mkdir(parents=True, exist_ok=True)
    clean_stale(out / "batches")                  # of dead processes only: a live batch's file is kept
    clean_stale(out, "sweep.h5.")
    done = {b for b, _, _ in _batches(sweep)
            if batch_path(out, b).exists() and _batch_ok(batch_path(out, b), sweep, stream, b)}
    final = out / "sweep.h5"
    with writing(final, fault="assemble") as tmp, h5py.File(tmp, "w") as h:
        merged = merge.Merged(sweep, h)
        _run_batches(sweep, out, merged, done, device, stream)
        merged.finish(_sweep_plan(sweep)[0])
    return final


def _run_batches(sweep: Sweep, out: Path, merged, done: set, device, stream) -> None:
    """Compute the batches not in ``done`` in order; each one's file (``_write_batch``) and merge
    (``merged.add``) run in two helper threads while the device computes the next batch, and are
    waited for before the next batch's are started (an error of either is raised here); the batch
    files of ``done`` are merged in their turn.  One progress line per computed batch."""
    total = len(sweep.points) * sweep.runs_per_point
    done_runs = sum(len(pi) for b, pi, _ in _batches(sweep) if b in done)
    new_runs, t0 = 0, time.perf_counter()
    writer, merger = ThreadPoolExecutor(1, "batch-writer"), ThreadPoolExecutor(1, "batch-merger")
    pending = []
    try:
        for b, pi, ri in _batches(sweep):
            if b in done:
                pending.append(merger.submit(lambda b=b: merged.add(b, merge.read(batch_path(out, b)))))
                continue
            pi, ri, r = compute_batch(sweep, b, device=device)
            for fu in pending:
                fu.result()                       # the previous batch is on disk and merged
            pending = [writer.submit(_write_batch, batch_path(out, b), pi, ri, r, sweep.digest,
                                     records=batch_records(sweep), proof=batches.proof(sweep, b)),
                       merger.submit(merged.add, b, merge.content(pi, ri, r, batch_records(sweep)))]
            new_runs += len(pi)
            done_runs += len(pi)
            rate = new_runs / (time.perf_counter() - t0)
            left = (total - done_runs) / rate if rate > 0 else float("nan")
            stream.write(f"  {done_runs}/{total} runs  {rate:8.1f} runs/s  ~{left:7.1f} s left\n")
            stream.flush()
        for fu in pending:
            fu.result()
    finally:
        for fu in pending:
            fu.cancel()
        writer.shutdown(wait=True)
        merger.shutdown(wait=True)


def _batch_ok(f: Path, sweep: Sweep, stream, b: int) -> bool:
    """A batch file already on disk: True when it proves to be batch ``b`` of this sweep, sound
    (``batches.problem``: checksums present and matching, its proof attributes and /point, /run);
    otherwise the reason is reported by name, the file removed and False returned; one of another
    sweep definition is refused (SceneError)."""
    damage = batches.problem(f, sweep, b)
    if damage is None:
        return True
    stream.write(f"  {f}: damaged ({damage}); computing it again\n")
    stream.flush()
    f.unlink()
    return False


def assemble(sweep: Sweep, out: Path, first_step: float) -> Path:
    """Merge the batch files of the folder ``out`` into DIR/sweep.h5 (``merge.Merged``), streamed:
    batch by batch into chunked datasets (/q (P, R, n_times, N+2), /nodes (P, R, n_times, N+1, 2),
    /forces (P, R, n_times, 4), /status, /newton_max, /class and /features/* (P, R)), each batch
    classified on its own (``store.class_datasets``: from the batch's settle state and final record),
    so that the client holds one batch at a time whatever the sweep's size; /settle_q (P, R, N+2)
    (3D: /settle_nodes (P, R, N+1, 3)) the settle states (attribute 'tau').  output.keep = "final"
    keeps the last record only (the classes need no other).  Self-describing (``store.describe``):
    dimension scales point (with the sweep axes as /coords/<axis>), run, tau, component, node,
    node_component; units; the scene as JSON in the 'scene_json' attribute.  Written to a temporary
    name, checksummed per dataset (as written), fsynced and renamed."""
    final = out / "sweep.h5"
    with writing(final, fault="assemble") as tmp, h5py.File(tmp, "w") as h:
        merged = merge.Merged(sweep, h)
        for b, _, _ in _batches(sweep):
            merged.add(b, merge.read(batch_path(out, b)))
        merged.finish(first_step)
    return final
