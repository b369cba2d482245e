"""Host cost of a sweep: a cProfile breakdown of ``run_sweep``, the classifier on synthetic final
shapes, and a digest of the merged store (to show that a code change leaves results bitwise equal).

    python benchmarks/sweep_host.py sweep [--points-bu 40 --points-a 50 --runs 1 --batch 250 ...] [--json F]
    python benchmarks/sweep_host.py classify [--runs 220000 --n 30 --times 11] [--json F]
    python benchmarks/sweep_host.py host [--sweep-file sweeps/paper_fig6_right_full.toml --times 11] [--json F]
    python benchmarks/sweep_host.py digest --out DIR [--keep final] [--json F] [--compare REF.json]   # sha256 of every dataset

``sweep``: a sweep of points-bu x points-a points (Bu log 0.5..1e4, a lin 0..1), ``--runs`` runs per
point, N = ``--n``, a short grid (``--steps`` uniform steps, first step ``--first-step``, growth_m
``--growth-m``; 0 for the scene defaults, i.e. the paper's grid) on the CPU device, so that the
host part dominates.  Prints wall time and the cumulative time (s) of the host stages, profiled in
the main thread (work that a helper thread does shows as the main thread's wait for it).
``classify``: ``classify.classify`` on ``--runs`` random final shapes, (runs, times, N+2), a
mixture of smooth arches and curls with 0..many self-crossings and 1 % NaN runs.
``host``: the whole host path of a full-size sweep file (default sweeps/paper_fig6_right_full.toml,
220 000 runs, its grid of ~6000 steps, with output.times set to ``--times``) with the kernels
replaced by a stub that builds the grid, the BDF tables and the record steps as ``engine.simulate``
does and returns synthetic records (``synthetic``, drawn once per batch shape, their cost listed
and taken out of ``host_s``), after waiting ``--device-s`` seconds per batch as the device's kernels
would (0.2 s per 20 000-run batch on an H200): scene building, noise, tables, batch writes, merging
and classification at Fig. 6 scale, and how much of it hides behind the device, without a GPU.
``digest``: sha256 of /q, /forces, /status, /class and every /features/* of a small fixed sweep
(48 runs, N = 10, 2 batches; ``--keep final``: with output.keep = "final"): run it before and
after a change and compare the JSON.

Run it from the repository root (it imports the checkout's warp_filament); WARP_CACHE_PATH sets
Warp's kernel cache.

Feeds docs/performance.md ("Host cost of a sweep").
"""
from __future__ import annotations

import argparse
import cProfile
import hashlib
import io
import json
import os
import pstats
import sys
import tempfile
import time

import numpy as np

# (label, module file suffix, function name): cumulative time of these functions, main thread
STAGES = [
    ("run_sweep (total, main thread)", "warp_filament/sweep.py", "run_sweep"),
    ("validated Scene per point/run (Sweep.point_scene)", "warp_filament/sweep.py", "point_scene"),
    ("  scene validation (scene.validate)", "warp_filament/scene.py", "validate"),
    ("initial noise (scene.noise)", "warp_filament/scene.py", "noise"),
    ("noise seeds (api.noise_seeds)", "warp_filament/api.py", "noise_seeds"),
    ("engine.simulate", "warp_filament/engine.py", "simulate"),
    ("stub engine: grid, tables, synthetic records (host mode)", "sweep_host.py", "stub_simulate"),
    ("  synthetic records (host mode)", "sweep_host.py", "synthetic"),
    ("  grid (grid.make_grid)", "warp_filament/grid.py", "make_grid"),
    ("  BDF tables (schemes.tables)", "warp_filament/schemes.py", "tables"),
    ("  kernels incl. copy back (engine._run_batch)", "warp_filament/engine.py", "_run_batch"),
    ("assemble merged store from the batch files (sweep.assemble)", "warp_filament/sweep.py", "assemble"),
    ("merge one batch into the store (merge.Merged.add, helper thread)", "warp_filament/merge.py", "add"),
    ("  classification (classify.classify)", "warp_filament/classify.py", "classify"),
    ("    crossing counts (classify.self_crossings)", "warp_filament/classify.py", "self_crossings"),
    ("  2D node positions (store.record_nodes)", "warp_filament/store.py", "record_nodes"),
    ("  record writes (h5py Dataset.__setitem__)", "h5py/_hl/dataset.py", "__setitem__"),
    ("  sha256 of what is written (hashlib update)", "~", "<method 'update' of '_hashlib.HASH' objects>"),
    ("batch file (sweep._write_batch, helper thread)", "warp_filament/sweep.py", "_write_batch"),
    ("  fsync", "~", "<built-in method posix.fsync>"),
    ("store description and checksums (store.add_checksums)", "warp_filament/store.py", "add_checksums"),
    ("main thread waits for a helper (Future.result)", "concurrent/futures/_base.py", "result"),
]
THREAD_PROFILES: list = []     # cProfile.Profile of each call run in a helper thread (``in_thread_profiled``)


def in_thread_profiled(fn):
    """``fn`` run under a profiler of its own (collected in THREAD_PROFILES), so that work done in a
    helper thread shows in the stage times (cProfile sees only the thread that enabled it)."""
    def run(*args, **kw):
        prof = cProfile.Profile()
        THREAD_PROFILES.append(prof)
        return prof.runcall(fn, *args, **kw)
    return run


def stage_times(prof: cProfile.Profile, *more: cProfile.Profile) -> dict:
    """{label: {calls, cum_s}} of STAGES over the profiles (main thread + helper threads: CPU-side
    seconds per stage, which may overlap in wall time)."""
    st = pstats.Stats(prof, *more, stream=io.StringIO())
    out = {}
    for label, suffix, name in STAGES:
        calls, cum = 0, 0.0
        for (fname, _line, func), (cc, nc, tt, ct, callers) in st.stats.items():
            if func == name and fname.endswith(suffix):
                calls += nc
                cum += ct
        out[label] = {"calls": calls, "cum_s": round(cum, 3)}
    return out


def sweep_dict(a) -> dict:
    integ = {}
    if a.steps:
        integ["steps"] = a.steps
    if a.growth_m:
        integ["growth_m"] = a.growth_m
    if a.first_step:
        integ["first_step"] = a.first_step
    d = {"filament": {"n_segments": a.n, "gamma": 0.5}, "initial": {"noise_variance": 1e-14, "seed": 0},
         "output": {"times": a.times},
         "sweep": {"runs_per_point": a.runs, "batch_runs": a.batch,
                   "axes": {"bu": {"log": [0.5, 1e4, a.points_bu]}, "a": {"lin": [0.0, 1.0, a.points_a]}}}}
    if integ:
        d["integrator"] = integ
    return d


def cmd_sweep(a) -> dict:
    from warp_filament.sweep import run_sweep, sweep_from_dict

    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        prof = cProfile.Profile()
        prof.enable()
        sw = sweep_from_dict(sweep_dict(a))
        run_sweep(sw, os.path.join(tmp, "s"), device=a.device, stream=io.StringIO())
        prof.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    res = {"what": "sweep", "points": len(sw.points), "runs_per_point": a.runs, "batch_runs": a.batch,
           "n": a.n, "times": a.times, "wall_s": round(wall, 3),
           "cpu_s": round(cpu, 3), "stages": stage_times(prof)}
    if a.pstats:
        prof.dump_stats(a.pstats)
    return res


def synthetic(runs: int, n: int, times: int, seed: int = 0) -> np.ndarray:
    """(runs, times, n+2) states: joint angles h * (k0 + k1 sin(pi s) + noise) with a curvature
    scale drawn per run from 0 (straight) to ~30 (curls of several turns); 1 % of runs get a NaN."""
    rng = np.random.default_rng(seed)
    s = (np.arange(1, n) / n)[None, None, :]
    scale = 10.0 ** rng.uniform(-2, 1.5, (runs, 1, 1))
    k = scale * (rng.normal(1.0, 1.0, (runs, 1, 1)) + rng.normal(0.0, 2.0, (runs, 1, 1)) * np.sin(np.pi * s)
                 + 0.3 * rng.normal(size=(runs, times, n - 1)))
    q = np.empty((runs, times, n + 2))
    q[..., :2] = rng.normal(size=(runs, 1, 2))
    q[..., 2] = rng.uniform(-np.pi, np.pi, (runs, 1))
    q[..., 3:] = k / n
    bad = rng.random(runs) < 0.01
    q[bad, -1, 5] = np.nan
    return q


def cmd_classify(a) -> dict:
    from warp_filament.classify import classify

    q = synthetic(a.runs, a.n, a.times)
    tau = np.linspace(0.0, 1.0, a.times)
    status = np.zeros(a.runs, dtype=np.int32)
    t0, c0 = time.perf_counter(), time.process_time()
    prof = cProfile.Profile()
    prof.enable()
    cls, feats = classify(tau, q, status)
    prof.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = stage_times(prof)
    digest = hashlib.sha256(np.ascontiguousarray(cls).tobytes()
                            + b"".join(np.ascontiguousarray(feats[k]).tobytes() for k in sorted(feats))).hexdigest()
    return {"what": "classify", "runs": a.runs, "n": a.n, "times": a.times, "wall_s": round(wall, 3),
            "cpu_s": round(cpu, 3), "self_crossings_s": st["    crossing counts (classify.self_crossings)"]["cum_s"],
            "class_counts": np.bincount(cls, minlength=4).tolist(), "sha256": digest[:16]}


def cmd_host(a) -> dict:
    import tomllib

    import warp_filament.sweep as S
    from warp_filament import schemes
    from warp_filament.classify import SETTLE_TAU
    from warp_filament.engine import BatchResult, record_steps
    from warp_filament.grid import make_grid

    d = tomllib.loads(open(a.sweep_file).read())
    d.setdefault("output", {})["times"] = a.times
    cache = {}

    def stub_simulate(theta0, x1, params, *, numerics, save, **kw):
        runs, n = theta0.shape
        nm = numerics
        m = nm.growth_m if nm.growth_m is not None else schemes.SCHEMES[nm.scheme].growth_m
        grid = make_grid(nm.steps, nm.first_step, m, save.times)
        schemes.tables(nm.scheme, grid)
        rec = record_steps(grid, save.times, save.log_times)
        if (runs, n, len(rec)) not in cache:             # drawn once: the stub's own cost stays apart
            cache[runs, n, len(rec)] = synthetic(runs, n, len(rec))
        q = cache[runs, n, len(rec)]
        time.sleep(a.device_s)                           # the device's time for the batch
        tau, settle_q = grid[rec], q[:, -2].copy()       # the settle state the engine records
        if getattr(save, "keep", "all") == "final":       # what the engine brings back then
            q, tau = q[:, -1:], tau[-1:]
        t_final = np.broadcast_to(np.asarray(params.t_final, dtype=float), (runs,))
        return BatchResult(tau=tau, t=t_final[:, None] * tau, q=q, forces=np.zeros(q.shape[:2] + (4,)),
                           status=np.zeros(runs, dtype=np.int32), newton_max=np.full(runs, 3, dtype=np.int32),
                           grid=grid, wall_s=0.0, device="stub", info={"steps_total": len(grid) - 1},
                           settle_q=settle_q, settle_tau=SETTLE_TAU)

    S.simulate = stub_simulate
    S._write_batch = in_thread_profiled(S._write_batch)
    if hasattr(S, "merge"):                          # the helper threads of this version's merge
        from warp_filament import store
        S.merge.Merged.add = in_thread_profiled(S.merge.Merged.add)
        S.merge.Merged._derived = in_thread_profiled(S.merge.Merged._derived)
        store.StreamedChecksum.add = in_thread_profiled(store.StreamedChecksum.add)
    with tempfile.TemporaryDirectory(dir=a.tmp) as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        prof = cProfile.Profile()
        prof.enable()
        sw = S.sweep_from_dict(d)
        S.run_sweep(sw, os.path.join(tmp, "s"), device="cpu", stream=io.StringIO())
        prof.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if a.pstats:
        prof.dump_stats(a.pstats)
    st = stage_times(prof, *THREAD_PROFILES)
    return {"what": "host", "sweep_file": a.sweep_file, "runs": len(sw.points) * sw.runs_per_point,
            "times": a.times, "device_s": a.device_s, "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "host_s": round(wall - st["  synthetic records (host mode)"]["cum_s"], 3), "stages": st}


DIGEST_SWEEP = """
[filament]
n_segments = 10
[initial]
seed = 3
[integrator]
uniform_steps = 400
growth_m = 8
[output]
times = 3
[sweep]
runs_per_point = 4
batch_runs = 24
[sweep.axes]
bu = {log = [5.0, 300.0, 6]}
a = [0.0, 1.0]
"""


def store_digest(path) -> dict:
    """sha256 (16 hex digits) of every dataset of a sweep store except /points and /axes."""
    import h5py

    out = {}
    with h5py.File(path, "r") as h:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith(("points", "axes")):
                v = np.ascontiguousarray(obj[()])
                data = v.tobytes() if v.dtype != object else b"\0".join(
                    x if isinstance(x, bytes) else str(x).encode() for x in v.reshape(-1))   # strings, not pointers
                out[name] = f"{v.dtype}{list(v.shape)}:" + hashlib.sha256(data).hexdigest()[:16]
        h.visititems(visit)
    return out


def cmd_digest(a) -> dict:
    import tomllib

    from warp_filament.sweep import run_sweep, sweep_from_dict

    d = tomllib.loads(DIGEST_SWEEP)
    d["output"]["keep"] = a.keep
    sw = sweep_from_dict(d)
    path = run_sweep(sw, a.out, device=a.device, stream=io.StringIO())
    res = {"what": "digest", "keep": a.keep, "store": str(path), "datasets": store_digest(path)}
    if a.compare:
        ref = json.load(open(a.compare))["datasets"]
        res["differ"] = sorted(k for k in set(ref) | set(res["datasets"]) if ref.get(k) != res["datasets"].get(k))
        res["identical"] = not res["differ"]
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["sweep", "classify", "host", "digest"])
    p.add_argument("--device", default="cpu")
    p.add_argument("--points-bu", type=int, default=40)
    p.add_argument("--points-a", type=int, default=50)
    p.add_argument("--runs", type=int, default=None, help="runs per point (sweep, default 1) or shapes (classify)")
    p.add_argument("--batch", type=int, default=250)
    p.add_argument("--n", type=int, default=30)
    p.add_argument("--times", type=int, default=11)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--growth-m", type=int, default=2)
    p.add_argument("--first-step", type=float, default=0.05)
    p.add_argument("--out", default=None, help="digest: sweep folder")
    p.add_argument("--pstats", default=None, help="sweep: write the cProfile stats here")
    p.add_argument("--json", default=None, help="also write the result here")
    p.add_argument("--keep", default="all", choices=("all", "final"), help="digest: the sweep's output.keep")
    p.add_argument("--compare", default=None, help="digest: a previous digest JSON; exit 1 if any dataset differs")
    p.add_argument("--sweep-file", default="sweeps/paper_fig6_right_full.toml", help="host: the sweep file")
    p.add_argument("--tmp", default=None, help="host: folder for the temporary sweep output")
    p.add_argument("--device-s", type=float, default=0.0,
                   help="host: seconds the stub waits per batch, as the device's kernels would (default 0)")
    a = p.parse_args(argv)
    if a.runs is None:
        a.runs = 220000 if a.what == "classify" else 1
    if a.what == "digest" and not a.out:
        p.error("digest needs --out")
    import warp as wp
    wp.config.quiet = True
    res = {"sweep": cmd_sweep, "classify": cmd_classify, "host": cmd_host, "digest": cmd_digest}[a.what](a)
    text = json.dumps(res, indent=1)
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    if res.get("identical") is False:
        sys.exit(1)


if __name__ == "__main__":
    sys.path.insert(0, os.getcwd())
    main()
