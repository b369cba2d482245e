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
the batch in flight and resumes where it stopped; ``DIR/sweep.h5`` is assembled (atomically)
from the batch files once all are there.  The sweep's definition is hashed into every file and a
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

from . import __version__, batches, options, provenance, validate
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


def compute_batch(sweep: Sweep, b: int, *, device: str | None = None):
    """Integrate batch ``b``: returns (point index (n,), run index (n,), engine.BatchResult, or
    engine3d.BatchResult3D for a 3D scene).
    Per-run parameters come from the point table of ``_sweep_plan`` by indexing, the noise of the
    batch's distinct run indices (run j: the scene's noise of run j); the engine call is
    ``api.simulate_kwargs`` of the point scene (the same as ``api.run``)."""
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
    theta0 = np.cumsum(noise(base, runs), axis=1)[inv]
    r = simulate(theta0, np.zeros((len(pi), 2)), params=RunParams(*params[pi].T, seeds=noise_seeds(base, runs)[inv]),
                 **options.split(**kwargs), device=device)
    return pi, ri, r


def record_arrays(r) -> dict:
    """Name -> per-run record array (runs, n_times, ...) of a batch result: 2D /q (N+2) and /forces
    (4); 3D /quaternions (N, 4), /nodes (N+1, 3), /frames_d1 (N, 3) and /forces (6)."""
    if hasattr(r, "q"):
        return {"q": r.q, "forces": r.forces}
    return {"quaternions": r.p, "nodes": r.nodes, "frames_d1": r.d1, "forces": r.forces}


def batch_records(sweep: Sweep) -> int | None:
    """Records a batch file keeps: all (None) with output.keep = "all"; with "final" the last one
    (the merged store keeps it; the classes need the settle state too, which a batch file holds
    apart: /settle_q, 3D /settle_nodes)."""
    return None if sweep.scene.output_keep == "all" else 1


def _write_batch(f: Path, pi, ri, r, digest: str, *, records: int | None = None, proof: dict | None = None) -> Path:
    """One batch file: /point, /run (n,), /tau (every record's grid time), /q (n, times, N+2),
    /forces (n, times, 4) of the last ``records`` records (None: all), /settle_q (n, N+2) (3D:
    /settle_nodes (n, N+1, 3)) the state at the settle time (attribute 'tau', ``classify.SETTLE_TAU``),
    /status, /newton_max (n,),
    each with its checksum, written to a temporary name unique to this process (two processes that
    compute the same batch, a rerun after a presumed-dead worker, cannot mix their bytes), fsynced
    and renamed to f (``atomic.writing``).  Node positions are not kept here: the merge
    computes them from /q (``store.record_nodes``).  proof: the attributes that tie the file to its
    sweep and batch (``batches.proof``; a file without them is not trusted by a resume)."""
    from .store import add_checksums, write_settle

    keep = slice(None) if records is None else slice(-records, None)
    f.parent.mkdir(parents=True, exist_ok=True)
    with writing(f, fault="batch", clean=False) as tmp:        # a name unique to this process
        with h5py.File(tmp, "w") as h:
            h["point"], h["run"] = pi, ri
            h["tau"] = r.tau
            for name, v in record_arrays(r).items():
                h[name] = v[:, keep]
            write_settle(h, r)
            h["status"] = r.status
            h["newton_max"] = r.newton_max
            h.attrs.update({"sweep_digest": digest, "device": r.device, "wall_s": r.wall_s,
                            "steps_total": r.info["steps_total"], "host": socket.gethostname(),
                            "pid": os.getpid(), "device_name": provenance.device_name(r.device), **(proof or {})})
            add_checksums(h)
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
    run one after another (``compute_batch``); a helper thread writes batch i while batch i+1 runs
    (one write in flight).  ``cluster.run_sweep_distributed`` runs them on Dask workers."""
    stream = sys.stderr if stream is None else stream
    out = Path(out_dir)
    preflight_sweep(sweep, out, device=device)
    (out / "batches").mkdir(parents=True, exist_ok=True)
    clean_stale(out / "batches")                  # of dead processes only: a live batch's file is kept
    clean_stale(out, "sweep.h5.")
    plan = list(_batches(sweep))
    fs = _sweep_plan(sweep)[0]
    total_runs = len(sweep.points) * sweep.runs_per_point
    done_runs = 0
    todo = []
    for b, pi, ri in plan:
        f = batch_path(out, b)
        if f.exists() and _batch_ok(f, sweep, stream, b):
            done_runs += len(pi)
        else:
            todo.append((b, pi, ri, f))
    t0 = time.perf_counter()
    new_runs = 0
    with ThreadPoolExecutor(max_workers=1) as writer:
        pending = None
        for b, pi, ri, f in todo:
            pi, ri, r = compute_batch(sweep, b, device=device)
            if pending is not None:
                pending.result()                                   # the previous batch is on disk
            pending = writer.submit(_write_batch, f, pi, ri, r, sweep.digest, records=batch_records(sweep),
                                    proof=batches.proof(sweep, b))
            new_runs += len(pi)
            done_runs += len(pi)
            el = time.perf_counter() - t0
            rate = new_runs / el
            left = (total_runs - done_runs) / rate if rate > 0 else float("nan")
            stream.write(f"  {done_runs}/{total_runs} runs  {rate:8.1f} runs/s  ~{left:7.1f} s left\n")
            stream.flush()
        if pending is not None:
            pending.result()
    return assemble(sweep, out, fs)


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


CHUNK_BYTES = 4 << 20      # target size of one HDF5 chunk of the merged store's record datasets


def assemble(sweep: Sweep, out: Path, first_step: float) -> Path:
    """Merge the batch files into DIR/sweep.h5, streamed: batch by batch into chunked datasets
    (/q (P, R, n_times, N+2), /nodes (P, R, n_times, N+1, 2), /forces (P, R, n_times, 4), /status, /newton_max, /class and
    /features/* (P, R)), each batch classified on its own (``store.class_datasets``: from the
    batch's settle state and final record), so that the client holds one batch at a time whatever the
    sweep's size; /settle_q (P, R, N+2) (3D: /settle_nodes (P, R, N+1, 3)) the settle states
    (attribute 'tau').  output.keep = "final" keeps the last record only (the classes need no
    other).  Self-describing (``store.describe``): dimension
    scales point (with the sweep axes as /coords/<axis>), run, tau, component, node,
    node_component; units; the scene as
    JSON in the 'scene_json' attribute.  Written to a temporary name,
    checksummed per dataset (block by block), fsynced and renamed."""
    import warp as wp

    from .classify import CLASS_CODES
    from .engine import STATUS_MESSAGES
    from .store import StreamedChecksum, add_checksums, class_datasets, describe, record_nodes

    pts = sweep.points
    P, R, n = len(pts), sweep.runs_per_point, sweep.scene.n_segments
    uniform = np.linspace(0.0, 1.0, sweep.scene.output_times)     # output.times records, stored as these
    with h5py.File(batch_path(out, 0), "r") as h:                  # grid times of every record (log ones too)
        tau = h["tau"][()] if "tau" in h else uniform.copy()
    tau[np.searchsorted(tau, uniform - 1e-12)] = uniform
    held = len(tau) if batch_records(sweep) is None else batch_records(sweep)   # records in a batch file
    tau_b = tau[-held:]
    keep = slice(None) if sweep.scene.output_keep == "all" else slice(-1, None)   # output.keep
    nt = len(tau_b[keep])
    contact = sweep.scene.contact
    devices, names = set(), {}
    final = out / "sweep.h5"
    with writing(final, fault="assemble") as tmp, h5py.File(tmp, "w") as h:
        h["points"] = pts
        h["points"].attrs["axes"] = json.dumps(sweep.names)
        for k, v in sweep.axes.items():
            h[f"axes/{k}"] = v
        for j, k in enumerate(sweep.names):                          # each axis as a coordinate of point
            h[f"coords/{k}"] = pts[:, j]
        h["tau"] = tau_b[keep]

        def records(name, *width):
            per_run = nt * math.prod(width) * 8
            rows = int(min(R, max(1, CHUNK_BYTES // per_run)))
            return h.create_dataset(name, (P, R, nt, *width), dtype=np.float64, chunks=(1, rows, nt, *width),
                                    fillvalue=np.nan)      # no compression: gzip saved 20 % at 1/10 the speed
        three = sweep.scene.dimension == 3
        widths = ({"quaternions": (n, 4), "nodes": (n + 1, 3), "frames_d1": (n, 3), "forces": (6,)} if three
                  else {"q": (n + 2,), "forces": (4,), "nodes": (n + 1, 2)})
        dsets = {name: records(name, *w) for name, w in widths.items()}
        settle_name, settle_width = ("settle_nodes", (n + 1, 3)) if three else ("settle_q", (n + 2,))
        settle = h.create_dataset(settle_name, (P, R, *settle_width), dtype=np.float64, fillvalue=np.nan,
                                  chunks=(1, int(min(R, max(1, CHUNK_BYTES // (math.prod(settle_width) * 8)))),
                                          *settle_width))               # the settle states (P, R, ...)
        dsets[settle_name] = settle
        first = "quaternions" if three else "q"
        ds = h.create_dataset("status", (P, R), dtype=np.int32, fillvalue=-1)
        dn = h.create_dataset("newton_max", (P, R), dtype=np.int32, fillvalue=0)
        targets = {**dsets, "status": ds, "newton_max": dn}                 # name -> dataset; features join below
        sums = {name: StreamedChecksum(d) for name, d in targets.items()}
        for b, _, _ in _batches(sweep):
            with h5py.File(batch_path(out, b), "r") as hb:
                if hb[first].shape[1] != held:
                    raise SceneError(f"batch {b} has {hb[first].shape[1]} records, {held} expected: "
                                     "batch files of different versions; use another --out")
                pi, ri = hb["point"][()], hb["run"][()]
                rec = {name: hb[name][()] for name in widths if name in hb}
                if settle_name not in hb:
                    raise SceneError(f"batch {b} has no /{settle_name}: a batch file of an older version; "
                                     "run the sweep again (its resume computes such batches anew)")
                sq, settle_tau = hb[settle_name][()], float(hb[settle_name].attrs["tau"])
                st, nw = hb["status"][()], hb["newton_max"][()]
                devices.add(str(hb.attrs["device"]))
                names[str(hb.attrs["device"])] = str(hb.attrs.get("device_name", hb.attrs["device"]))
            if three:                                                # 3D batches carry their nodes
                feats = class_datasets(tau_b, None, st, None, rec["nodes"], d1=rec["frames_d1"], settle_tau=settle_tau,
                                       settle_nodes=sq)
            else:
                feats = class_datasets(tau_b, rec["q"], st, contact, None, settle_q=sq, settle_tau=settle_tau)
                rec["nodes"] = record_nodes(rec["q"][:, keep])          # 2D batches: from the kept /q (keep twice is a no-op)
            rec = {name: v[:, keep] for name, v in rec.items()}
            rec[settle_name] = sq
            settle.attrs["tau"] = settle_tau
            for key, v in feats.items():
                if key not in targets:                       # class and features, (P, R) each
                    targets[key] = h.create_dataset(key, (P, R), dtype=np.asarray(v).dtype)
                    sums[key] = StreamedChecksum(targets[key])
            for p in np.unique(pi):                  # a batch is a contiguous range of (point, run)
                sel = np.nonzero(pi == p)[0]
                r0, r1 = int(ri[sel[0]]), int(ri[sel[-1]]) + 1
                parts = {**{name: rec[name][sel] for name in dsets}, "status": st[sel], "newton_max": nw[sel],
                         **{key: np.asarray(v)[sel] for key, v in feats.items()}}
                for name, v in parts.items():       # written in C order: hashed as written (no read back)
                    targets[name][p, r0:r1] = v
                    sums[name].add(p * R + r0, v)
        if three:
            from .engine3d import STATUS_MESSAGES3D as STATUS_MESSAGES
        ds.attrs["codes"] = json.dumps(STATUS_MESSAGES)
        h["class"].attrs["codes"] = json.dumps(CLASS_CODES)
        h.attrs.update({"sweep_digest": sweep.digest, "definition": json.dumps(sweep.definition, default=str),
                        "warp_filament_version": __version__, "warp_version": wp.config.version,
                        "devices": json.dumps(sorted(devices)), "first_step": first_step,
                        "runs_per_point": R, "scene_json": json.dumps(sweep.scene.to_dict())})
        provenance.write(h, names)
        describe(h, ("point", "run"), n)
        add_checksums(h, {name: c.digest() for name, c in sums.items()})
    return final
