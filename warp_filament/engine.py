"""Time stepping on the device: allocate a batch, launch the kernels chunk by chunk, collect records.

``simulate`` is the one entry point.  Every run of a batch has its own (Bu, a, C, gamma, t_final)
and initial state; all share the grid in rescaled time tau = t / t_final.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from . import drive, effects, schemes, validate
from .grid import make_grid
from . import kernels as K

STATUS_MESSAGES = {
    K.STATUS_OK: "ok",
    K.STATUS_NEWTON: "Newton iteration did not converge (step too large for this run?)",
    K.STATUS_NONFINITE: "non-finite value in the state",
    K.STATUS_SINGULAR: "singular system (an exactly straight filament, or float32 too coarse for a nearly "
                       "straight one: use float64 or solver = \"dense\")",
    K.STATUS_CROSSED: "two segments crossed within one step despite the steric contact (the step is too "
                      "large for the approach speed: use more steps, a larger contact range or strength)",
}


@dataclass
class BatchResult:
    """Records of one batch.  Shapes: t (n_times,) in tau units times t_final per run,
    q (runs, n_times, N+2) = (x_1, y_1, theta_1, alpha_2..alpha_N), forces (runs, n_times, 4) =
    (f_0x, f_0y, f_Nx, f_Ny), status (runs,) codes, newton_max (runs,) worst Newton count."""
    tau: np.ndarray
    t: np.ndarray          # (runs, n_times) physical times
    q: np.ndarray
    forces: np.ndarray
    status: np.ndarray
    newton_max: np.ndarray
    grid: np.ndarray
    wall_s: float
    device: str
    info: dict = field(default_factory=dict)


def pick_device(device: str | None = None) -> str:
    wp.init()
    if device in (None, "", "auto"):
        return "cuda" if wp.is_cuda_available() else "cpu"
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise ValueError(f"--device {device}: no CUDA device is available here (use cpu)")
    if device not in ("cpu",) and not device.startswith("cuda"):
        raise ValueError(f"--device must be 'cpu' or 'cuda[:i]', got {device!r}")
    return device


def record_steps(grid: np.ndarray, n_times: int, log_times: int = 0, log_from: float = 1e-12) -> np.ndarray:
    """Grid indices of the records: n_times uniformly spaced in tau (0 and 1 included), plus
    ``log_times`` grid points spaced about evenly in log tau from ``log_from`` to the end of the
    geometric start (for the early transient: mode peak times reach 1e-6 tau)."""
    want = np.linspace(0.0, 1.0, n_times)
    idx = np.searchsorted(grid, want - 1e-12)
    idx = np.clip(idx, 0, len(grid) - 1)
    bad = np.abs(grid[idx] - want) > 1e-9
    if np.any(bad):
        raise ValueError(f"output.times = {n_times}: record times must lie on the grid; "
                         f"choose integrator.steps as a multiple of output.times - 1")
    if log_times > 0:
        steps = np.diff(grid)
        geo_end = int(np.argmax(steps >= steps.max() * (1 - 1e-9)))     # first full-size step
        lo = max(log_from, grid[1])
        hi = grid[geo_end]
        if hi > lo:
            targets = np.geomspace(lo, hi, log_times)
            extra = np.clip(np.searchsorted(grid, targets), 1, geo_end)
            idx = np.union1d(idx, extra)
    return idx


def auto_first_step(theta0: np.ndarray, bu: np.ndarray, t_final: np.ndarray, fraction: float = 1e-5) -> float:
    """First step (units of t_final): ``fraction`` of the shortest onset time of the batch.

    The onset time is the time the ends take to consume the shortening that the initial shape
    already holds, h sum 2 sin^2(theta_i / 2) / (2 Bu t_final); before it the compression force is
    ~1/amplitude^2 and every mode the discretisation carries can grow at once (a smooth start is
    no slower than noise: round-off seeds the fast modes).  theta0: (runs, N); bu, t_final: (runs,)."""
    n = theta0.shape[1]
    shortening = np.sum(2.0 * np.sin(0.5 * theta0) ** 2, axis=1) / n
    onset = shortening / (2.0 * bu * t_final)
    onset = onset[np.isfinite(onset) & (onset > 0)]
    if onset.size == 0:
        return 1e-16
    return float(np.clip(fraction * onset.min(), 1e-200, 1e-6))


def bytes_per_run(n: int, n_records: int, precision: str = "float64", solver: str = "chain",
                  contact: bool = False) -> int:
    """Device memory one run of a batch needs (bytes): scratch, factors, history and records."""
    m = n + 2
    words = (K.HISTORY + 12) * n + 2 * K.HISTORY + 2 * m + 16 + n_records * (m + 4) + (5 * (n + 1) if contact else 0)
    words += int(np.prod(K.factor_shape(n, solver)))
    return words * (4 if precision == "float32" else 8) + (m if solver == "dense" else 1) * 4 + 8


def sub_progress(progress, sl: slice, runs: int):
    """The progress callback (done, total) of sub-batch ``sl`` of a ``runs``-run batch, reported as
    filament-steps of the whole batch (None stays None)."""
    if progress is None:
        return None
    return lambda d, t: progress(sl.start * t + d * (sl.stop - sl.start), runs * t)


def memory_budget(device: str, fraction: float = 0.8) -> int:
    """Bytes a batch may use on ``device``: ``fraction`` of its free memory (CPU: of MemAvailable)."""
    if device.startswith("cuda"):
        return int(fraction * wp.get_device(device).free_memory)
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(fraction * int(line.split()[1]) * 1024)
    except OSError:
        pass
    return 8 << 30


ONCHIP_AUTO_BLOCK = 96       # on-chip kernel chosen automatically where a block of this many runs fits


def onchip_auto(n: int, precision: str, solver: str, switches: dict) -> bool:
    """Whether ``simulate`` picks the on-chip kernel (storage None on CUDA): the fused chain's
    physics and a block of at least ONCHIP_AUTO_BLOCK runs in shared memory (N <= 33 in float64, 37 in float32).
    Measured on an H100 without reuse_first (docs/performance.md, session 4): 1.9x the global fused
    kernel at N = 10 (block 256), 1.13x at N = 30 (block 96), 0.46x at N = 100 (block 32)."""
    return effects.fusable(solver, switches) and K.onchip_block(n, precision) >= ONCHIP_AUTO_BLOCK


AOT_ARCH_ENV = "WARP_FILAMENT_AOT_ARCH"
AOT_DIR_ENV = "WARP_FILAMENT_AOT_DIR"
_precompiled: set = set()     # variants compiled ahead of time by this process
_compiled_modules: set = set()   # (arch, module name) compiled ahead of time by this process


def precompile(variant: dict) -> None:
    """With the environment variable WARP_FILAMENT_AOT_ARCH set to a CUDA architecture (90 for
    H100/H200), compile the kernels of ``variant`` (keywords of ``kernels.build``) ahead of
    time for that GPU, as cubin and PTX, both as given and as a CUDA device would build them (fused
    chain iteration), into a kernel-cache tree under WARP_FILAMENT_AOT_DIR (default .aotcache).
    A machine without a GPU runs a job on the CPU device to prepare the cache that a GPU machine
    then loads instead of compiling (25-35 s per module there; bench/gpu_session.sh).  Does
    nothing when the variable is unset."""
    arch = os.environ.get(AOT_ARCH_ENV)
    key = (arch, tuple(sorted(variant.items())))
    if not arch or key in _precompiled:
        return
    _precompiled.add(key)
    fusable = effects.fusable(variant["solver"], variant)
    todo = [{**variant, "fused": fused} for fused in sorted({variant["fused"], True} if fusable else {variant["fused"]})]
    if variant.get("storage") is None and onchip_auto(variant["n"], variant["precision"], variant["solver"], variant):
        todo.append({**variant, "fused": True, "storage": "shared", "reuse_first": False})   # CUDA's automatic choice
    modules = []
    for v in todo:
        k = K.build(**v)
        modules += [m for m in (k.init.module, k.advance.module, k.record.module) if m not in modules]
    compile_aot(modules, arch)


def compile_aot(modules, arch) -> None:
    """Compile Warp ``modules`` for CUDA architecture ``arch`` as cubin and PTX into the kernel-cache
    tree under WARP_FILAMENT_AOT_DIR (the layout a GPU machine's kernel cache loads); a module already
    compiled for ``arch`` by this process is skipped."""
    import shutil
    import tempfile

    root = os.path.join(os.environ.get(AOT_DIR_ENV, ".aotcache"), wp.config.version)
    for mod in modules:
        if (arch, mod.name) in _compiled_modules:
            continue
        _compiled_modules.add((arch, mod.name))
        with tempfile.TemporaryDirectory() as tmp:
            for use_ptx in (False, True):
                wp.compile_aot_module(mod, arch=int(arch), module_dir=tmp, use_ptx=use_ptx)
            for name in os.listdir(tmp):
                dest = os.path.join(root, name.split(".sm")[0].removesuffix(".meta").removesuffix(".cu"))
                os.makedirs(dest, exist_ok=True)
                shutil.move(os.path.join(tmp, name), os.path.join(dest, name))


def predictor_used(k, extra: int) -> int:
    """The extra predictor points kernels ``k`` use: ``extra``, or 0 where they take the scheme's
    predictor only (``k.extended_predictor``: the on-chip kernel)."""
    return int(extra) if k.extended_predictor else 0


def simulate(theta0: np.ndarray, x1: np.ndarray, bu, a, clamp, gamma, t_final, *,
             scheme: str = "bdf3", steps: int = 2000, first_step: float | None = None, growth_m: int | None = None,
             n_times: int = 11, log_times: int = 0, precision: str = "float64", device: str | None = None,
             max_newton: int = 20, newton_rtol: float | None = None, clamp_on: bool | None = None,
             reuse_jacobian: bool = True, newton_keep: float = 0.05, closed_jacobian: bool = True,
             solver: str = "chain", protocol: str = "constant", protocol_time: float | None = None,
             forces: bool = True, ends: str = "driven", flow=None, kt: float = 0.0, noise_seeds=None,
             contact=None, fused: bool | None = None, block_dim: int | None = None, max_bytes: int | None = None,
             progress=None, chunk_steps: int = 250, storage: str | None = None,
             factor_precision: str | None = None, reuse_first: bool | None = None,
             onchip_layout: str = "full", solve_precision: str | None = None, mixed_switch: float = 0.02,
             mixed_newton_rtol: float | None = None, newton_test: str = "update",
             predictor_extra: int | None = None) -> BatchResult:
    """Integrate a batch.  theta0: (runs, N) segment angles at t = 0; x1: (runs, 2) proximal end;
    bu, a, clamp, gamma, t_final: scalars or (runs,) arrays (clamp is C; None/0 with clamp_on False
    compiles the clamp out).  solver: "chain" (O(N) link-by-link elimination) or "dense"
    (LU with pivoting, the reference).  protocol, protocol_time: the drive's speed profile
    (``drive.py``; shared by the batch).  forces: False compiles the force solve out of the
    record kernel (forces NaN).  ends: "driven" (the paper) or "free" (no end constraint, no
    drive; x_1 is integrated).  flow: velocity gradient G = ((gxx, gxy), (gyx, gyy)) of a background
    flow u = G x (None: off).  kt: temperature of the Brownian forces (0: off; bdf1 only);
    noise_seeds: (runs,) int seeds of each run's random stream.  contact: (range, strength) of the
    steric repulsion U = strength sum (range / d - 1)^2 between interior nodes and segments more than
    one link away (None: off; dense solver only).  fused: the chain solver's three-pass Newton
    iteration (``kernels.build``); None: on for CUDA devices (2.3x faster there, it halves
    the memory traffic), off on the CPU (1.4x slower there: it computes more sines); measured in
    docs/performance.md.
    block_dim: CUDA threads per block of the stepping kernel (one thread per run; None: 256, or the
    on-chip kernel's own choice).  storage: "shared" runs the fused chain iteration on chip
    (``kernels.build``: per-run scratch in shared memory, factors in factor_precision,
    default float32), "global" in global memory; None: "shared" on CUDA where
    ``engine.onchip_auto`` says it fits and is faster, else "global" (where it does not fit, "shared"
    falls back to the global fused kernel; ``info["storage"]`` says what ran).  reuse_first:
    simplified Newton keeps the first factorisation at iteration 2 as well (None: off; +4 % on chip
    on an H100, but on the Fig. 6 batch it moves 5 of 20 000 final classes and flags 5 more runs,
    docs/performance.md).  onchip_layout: what the on-chip kernel holds per link (``kernels.onchip_bytes``).
    solve_precision: "float32" (float64 state, on-chip kernel) runs the Newton step's linear algebra
    in float32 from rescaled time ``mixed_switch`` on, with the residual and the state in float64
    (``kernels.build``); before it, through the singular start (where the end constraint's 2x2
    complement is of the order of the noise squared and float32 finds it singular), in float64.
    None: the state precision throughout.  newton_test: when a Newton iterate is accepted: "update"
    (the largest correction within newton_rtol of the largest angle), "rate" (also when the
    contraction-rate estimate of the new iterate's error is) or "carried" (the rate test from the
    first iteration on, with the previous step's rate): ``kernels.newton.newton_tally_carried``; 2D kernels.
    predictor_extra: the Newton predictor extrapolates through order + predictor_extra history
    points where there are that many, and a step whose Newton iteration fails from it is tried again
    from the scheme's own (``schemes.predictor``; None: ``schemes.PREDICTOR_EXTRA``, 0 with thermal
    noise; global-memory kernels: ``info["predictor_extra"]`` says what ran).
    Every argument is checked first by ``validate.simulate_args`` (shapes, dtypes and ranges of the
    per-run arrays, integer counts, known names, the effect rules; SceneError, a ValueError, with the
    scene's message for the field), and the batch by ``validate.check_memory`` (records in host
    memory, one run on the device) before anything is allocated.
    max_bytes: device memory the batch may use (default: 80 % of the
    free memory); a larger batch is run as consecutive sub-batches with the same grid, which gives
    the same numbers (runs are independent).  progress(done_steps, total_steps) is called after each launch of at
    most chunk_steps steps.  Returns a BatchResult."""
    v = validate.simulate_args(theta0, x1, bu, a, clamp, gamma, t_final, scheme=scheme, steps=steps,
                               first_step=first_step, growth_m=growth_m, n_times=n_times, log_times=log_times,
                               precision=precision, max_newton=max_newton, newton_rtol=newton_rtol,
                               newton_keep=newton_keep, solver=solver, protocol=protocol,
                               protocol_time=protocol_time, forces=forces, ends=ends, flow=flow, kt=kt,
                               noise_seeds=noise_seeds, contact=contact, block_dim=block_dim, max_bytes=max_bytes,
                               chunk_steps=chunk_steps, newton_test=newton_test, solve_precision=solve_precision,
                               onchip_layout=onchip_layout, storage=storage, predictor_extra=predictor_extra)
    theta0, x1, per_run, scheme, steps, first_step, growth_m, n_times, log_times, precision = (v[k] for k in (
        "theta0", "x1", "per_run", "scheme", "steps", "first_step", "growth_m", "n_times", "log_times", "precision"))
    max_newton, newton_rtol, newton_keep, solver, protocol, protocol_time, forces, ends, flow, kt = (v[k] for k in (
        "max_newton", "newton_rtol", "newton_keep", "solver", "protocol", "protocol_time", "forces", "ends", "flow",
        "kt"))
    noise_seeds, contact, block_dim, max_bytes, chunk_steps = (v[k] for k in (
        "noise_seeds", "contact", "block_dim", "max_bytes", "chunk_steps"))
    runs, n = theta0.shape
    device = pick_device(device)
    if clamp_on is None:
        clamp_on = bool(np.any(per_run["clamp"] != 0.0))
    sch = schemes.SCHEMES[scheme]
    validate.check_memory(runs, n, validate.record_count(n_times, log_times), steps, precision=precision,
                          solver=solver, contact=contact is not None, device=device,
                          device_budget=memory_budget(device) if max_bytes is None else None)
    mixed = precision == "mixed"              # float64 through the singular start, float32 after
    first_precision = "float64" if mixed else precision
    rtol_of = {"float64": 1e-10, "float32": 1e-5}
    if newton_rtol is None:
        newton_rtol = rtol_of[first_precision]
    switches = effects.switches(clamp_on=clamp_on, protocol=protocol, forces=forces, ends=ends, flow=flow, kt=kt,
                                contact=contact)
    if noise_seeds is None:
        noise_seeds = np.arange(runs)
    noise_seeds = np.asarray(noise_seeds, dtype=np.int64) % (2**31 - 1)
    if first_step is None:
        first_step = auto_first_step(theta0, per_run["bu"], per_run["t_final"])
    m = growth_m if growth_m is not None else sch.growth_m
    grid = make_grid(steps, first_step, m, n_times)
    cder, cpred, order = schemes.tables(scheme, grid)
    cpx, npred = schemes.predictor(scheme, grid, v["predictor_extra"])
    rec = record_steps(grid, n_times, log_times)
    if fused is None:
        fused = device.startswith("cuda")
    def kernels(prec, solve32=False):
        """The kernels of this batch in precision ``prec`` (storage, reuse and layout decided here);
        solve32: the on-chip kernel's linear algebra in float32."""
        store = storage
        if store is None:
            store = "shared" if device.startswith("cuda") and onchip_auto(n, prec, solver, switches) else "global"
        reuse = bool(reuse_first)
        variant = dict(n=n, precision=prec, reuse_jacobian=bool(reuse_jacobian),
                       closed_jacobian=bool(closed_jacobian), solver=solver, fused=bool(fused), **switches)
        if store != "global" or reuse:
            variant.update(storage=store, factor_precision=factor_precision, reuse_first=bool(reuse),
                           block=int(block_dim or 0) if store == "shared" else 0)
            if store == "shared" and onchip_layout != "full":
                variant.update(layout=onchip_layout)
            if solve32:
                variant.update(solve_precision="float32")
        kk = K.build(**variant)
        precompile(variant)
        return kk, reuse
    k, reuse_used = kernels(first_precision)
    after = None
    k_after = None
    if mixed:                                 # the switch: the first grid point at or after tau_switch
        k_after = kernels("float32")[0]
    elif solve_precision == "float32" and precision == "float64" and k.storage == "shared":
        k_after = kernels("float64", solve32=True)[0]       # float64 linear algebra through the singular start
    if k_after is not None:
        sw = int(np.searchsorted(grid, mixed_switch, side="left"))
        if not 0 < sw < len(grid) - 1:
            raise validate.SceneError(f"simulate: mixed_switch = {mixed_switch!r} must lie inside the run "
                                      f"(0, 1) of rescaled time, past the first step")
        rtol_after = newton_rtol           # the float32 solve: the same tolerance
        if mixed:
            rtol_after = rtol_of["float32"] if mixed_newton_rtol is None else mixed_newton_rtol
        after = dict(k=k_after, step=sw, newton_rtol=rtol_after, block_dim=int(k_after.block or block_dim or 256))
    block_dim = k.block or block_dim or 256
    tables = dict(grid=grid, cder=cder, cpred=cpred, cpx=cpx, order=order, npred=npred, rec=rec,
                  dsp=drive.displacement(protocol, protocol_time, grid), spd=drive.speed(protocol, protocol_time, grid),
                  effects=effects.pack(flow=flow, kt=kt, contact=contact),
                  block_dim=int(block_dim), max_newton=max_newton, newton_rtol=newton_rtol, newton_keep=newton_keep,
                  newton_test=newton_test)
    budget = memory_budget(device) if max_bytes is None else int(max_bytes)
    fit = max(1, budget // bytes_per_run(n, len(rec), first_precision, solver, switches["contact"]))
    parts = []
    for lo in range(0, runs, fit):
        sl = slice(lo, min(lo + fit, runs))
        prog = sub_progress(progress, sl, runs)
        parts.append(_run_batch(k, device, first_precision, solver, tables, theta0[sl], x1[sl],
                                {key: v[sl] for key, v in per_run.items()}, noise_seeds[sl], prog, chunk_steps,
                                after=after))
    tau = grid[rec]
    info = {"steps_total": len(grid) - 1, "scheme": scheme, "precision": precision, "solver": solver,
            "protocol": protocol, "ends": ends, "first_step": first_step, "growth_m": m,
            "contact": None if contact is None else [float(v) for v in contact],
            "fused": bool(fused) or k.storage == "shared",
            "storage": k.storage, "block_dim": int(block_dim), "reuse_first": bool(reuse_used),
            "onchip_layout": getattr(k, "layout", "full"), "solve_precision": getattr(k, "solve_precision", precision),
            "newton_test": newton_test, "predictor_extra": predictor_used(k, v["predictor_extra"])}
    if after is not None:
        info["predictor_extra_after"] = predictor_used(after["k"], v["predictor_extra"])
        info.update(mixed_switch_step=after["step"], mixed_switch_tau=float(grid[after["step"]]),
                    storage_after=after["k"].storage, solve_precision_after=after["k"].solve_precision)
    if len(parts) > 1:
        info.update(sub_batches=len(parts), runs_per_sub_batch=fit)
    q, f, st, nm = (np.concatenate([p[i] for p in parts]) for i in range(4))
    return BatchResult(tau=tau, t=per_run["t_final"][:, None] * tau[None, :], q=q, forces=f, status=st,
                       newton_max=nm, grid=grid, wall_s=sum(p[4] for p in parts), device=device, info=info)


def _run_batch(k, device, precision, solver, tb, theta0, x1, per_run, noise_seeds, progress, chunk_steps,
               after=None):
    """One device batch on the kernels ``k`` and the host tables ``tb`` of ``simulate``.
    after: None, or {k, step, newton_rtol, block_dim}: from grid point ``step`` on, continue on the
    kernels ``k`` from the state reached: float32 kernels (the mixed scheme; the state that persists
    between launches -- angles, history rings, end offsets, status, iteration counts -- is converted,
    the per-iteration scratch made anew), or kernels of the same state precision (float32 linear
    algebra: the same arrays).  Returns (q, forces, status, newton_max, wall_s) as numpy
    arrays (float64 records)."""
    runs, n = theta0.shape
    M = n + 2
    rec = tb["rec"]
    with wp.ScopedDevice(device):
        run_major = not wp.get_device(device).is_cuda

        def alloc(kk, state=None):
            """Device arrays of the kernels kk: tables and per-run parameters in kk's precision, the
            persistent state from ``state`` (numpy, a previous alloc's) or zeros, fresh scratch."""
            S = kk.scalar
            npdt = np.float64 if S == wp.float64 else np.float32

            def arr(x):
                return wp.array(np.ascontiguousarray(x, dtype=npdt), dtype=S)

            def scratch(*shape, dtype=S):
                """Per-run work array indexed [..., run]: run index fastest on the GPU (coalesced
                across threads), slowest on the CPU (one thread walks one run's data contiguously)."""
                if not run_major:
                    return wp.zeros(shape, dtype=dtype)
                a = wp.zeros((shape[-1],) + shape[:-1], dtype=dtype)
                return a.transpose(tuple(range(1, len(shape))) + (0,))

            d = {"S": S, "arr": arr}
            d["th"] = scratch(n, runs)
            d["hist"] = scratch(K.HISTORY, n, runs)
            d["xs"] = scratch(K.HISTORY, 2, runs)
            d["lam"] = scratch(K.HISTORY, 2, runs)
            d["g0"] = scratch(2, runs)
            d["status"] = wp.zeros(runs, dtype=int)
            d["iters"] = wp.zeros(runs, dtype=int)
            if state is not None:
                for key in ("th", "hist", "xs", "lam", "g0"):
                    d[key].assign(arr(state[key]))
                for key in ("status", "iters"):
                    d[key].assign(wp.array(state[key], dtype=int))
            d["par"] = {key: arr(v) for key, v in per_run.items()}
            d["x1d"] = arr(x1.T)
            d["om"], d["bvec"], d["cs"], d["sn"] = (scratch(n, runs) for _ in range(4))
            d["fx"], d["fy"], d["tq"] = (scratch(n, runs) for _ in range(3))
            d["dfx"], d["dfy"], d["dtq"] = (scratch(n, runs) for _ in range(3))
            d["res"], d["x"] = scratch(M, runs), scratch(M, runs)
            d["jac"] = scratch(*K.factor_shape(n, solver), runs)
            d["piv"] = scratch(M if solver == "dense" else 1, runs, dtype=int)
            d["ctc"] = scratch(5, n + 1, runs) if kk.contact else scratch(1, 1, 1)
            d["q_out"] = wp.zeros((runs, len(rec), M), dtype=S)
            d["f_out"] = wp.zeros((runs, len(rec), 4), dtype=S)
            d["tau"], d["cder"], d["cpred"], d["cpx"] = (arr(tb[key]) for key in ("grid", "cder", "cpred", "cpx"))
            d["dsp"], d["spd"] = arr(tb["dsp"]), arr(tb["spd"])
            d["order"] = wp.array(tb["order"], dtype=int)
            d["npred"] = wp.array(tb["npred"], dtype=int)
            d["seeds"] = wp.array(noise_seeds.astype(np.int32), dtype=int)
            pk = K.packs("float64" if S == wp.float64 else "float32")      # the kernels' parameter structs
            d["pk"] = pk
            d["grid_s"] = K.fill(pk.Grid, **{key: d[key] for key in ("tau", "dsp", "spd", "cder", "cpred", "cpx", "order",
                                                                 "npred")})
            p = d["par"]
            d["runs_s"] = K.fill(pk.Runs, bu=p["bu"], a=p["a"], cc=p["clamp"], gam=p["gamma"], tfin=p["t_final"],
                                 x1=d["x1d"], seeds=d["seeds"])
            d["state_s"] = K.fill(pk.State, **{key: d[key] for key in ("th", "hist", "lam", "xs", "g0", "status",
                                                                      "iters")})
            d["scratch_s"] = K.fill(pk.Scratch, **{key: d[key] for key in pk.Scratch.vars})
            d["effects_s"] = K.fill(pk.Effects, **{key: arr(v) if isinstance(v, np.ndarray) else v
                                                    for key, v in tb["effects"].items()})   # effects.pack
            return d

        def packs(d):
            return [d["grid_s"], d["runs_s"], d["state_s"], d["scratch_s"], d["effects_s"]]

        cur = alloc(k)
        cur["th"].assign(cur["arr"](theta0.T))
        kk, rtol, bdim = k, tb["newton_rtol"], tb["block_dim"]
        t_start = time.perf_counter()
        wp.launch(kk.init, dim=runs, inputs=packs(cur))
        phases = [(cur, [])]             # (arrays of a precision phase, the record slots it filled)

        def do_record(j, step):
            d = cur
            wp.launch(kk.record, dim=runs, inputs=[int(step), int(j)] + packs(d) + [d["q_out"], d["f_out"]])
            phases[-1][1].append(j)

        do_record(0, 0)
        total = int(rec[-1])
        switch = None if after is None else int(after["step"])
        for j in range(1, len(rec)):
            begin = int(rec[j - 1])
            while begin < rec[j]:
                if switch is not None and begin == switch and after["k"].scalar == kk.scalar:
                    kk, bdim, switch = after["k"], after["block_dim"], None     # same state: other kernels only
                if switch is not None and begin == switch:          # mixed scheme: on to float32
                    state = {key: cur[key].numpy() for key in ("th", "hist", "xs", "lam", "g0", "status", "iters")}
                    for key in [key for key in cur if key not in ("q_out", "f_out")]:
                        del cur[key]                # only the records of the float64 phase stay on the device
                    kk, rtol, bdim = after["k"], after["newton_rtol"], after["block_dim"]
                    cur = alloc(kk, state)
                    phases.append((cur, []))
                    switch = None
                end = min(int(rec[j]), begin + chunk_steps)
                if switch is not None and begin < switch < end:
                    end = switch
                d = cur
                nw = K.fill(d["pk"].Newton, max_newton=int(tb["max_newton"]), rtol=float(rtol),
                            rate_test=validate.NEWTON_TESTS.index(tb["newton_test"]),
                            keep=float(tb["newton_keep"]))
                wp.launch(kk.advance, dim=runs, block_dim=bdim, inputs=[begin, end] + packs(d) + [nw])
                begin = end
                if progress is not None:
                    wp.synchronize_device(device)
                    progress(end, total)
            do_record(j, rec[j])
        wp.synchronize_device(device)
        wall = time.perf_counter() - t_start
        q = np.empty((runs, len(rec), M))
        f = np.empty((runs, len(rec), 4))
        for d, slots in phases:
            q[:, slots] = d["q_out"].numpy()[:, slots]
            f[:, slots] = d["f_out"].numpy()[:, slots]
        return q, f, cur["status"].numpy(), cur["iters"].numpy(), wall
