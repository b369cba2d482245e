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

from . import drive, effects, schemes, validate, variants
from .engine_args import check_device_and_progress
from .classify import SETTLE_TAU
from .grid import run_grid
from . import kernels as K
from .options import Kernel, Numerics, Physics, RunParams, SaveAt

RTOL = {"float64": 1e-10, "float32": 1e-5}     # default Newton tolerances (relative to the largest angle)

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
    """Records of one batch (with ``SaveAt(keep="final")`` the last one only, n_times = 1).
    Shapes: tau (n_times,) record times in tau units, t (runs, n_times) = t_final tau per run,
    q (runs, n_times, N+2) = (x_1, y_1, theta_1, alpha_2..alpha_N), forces (runs, n_times, 4) =
    (f_0x, f_0y, f_Nx, f_Ny), status (runs,) codes, newton_max (runs,) worst Newton count;
    settle_q (runs, N+2): the state at the settle time settle_tau (``classify.SETTLE_TAU``, a grid
    point of every run), which the engine records whatever records the user keeps and from which,
    with the final record, every store classifies (``classify.settle_records``)."""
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
    settle_q: np.ndarray | None = None
    settle_tau: float | None = None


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
                         f"choose integrator.uniform_steps as a multiple of output.times - 1")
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


AOT_ARCH_ENV = "WARP_FILAMENT_AOT_ARCH"
AOT_DIR_ENV = "WARP_FILAMENT_AOT_DIR"
_precompiled: set = set()     # variants compiled ahead of time by this process
_compiled_modules: set = set()   # (arch, module name) compiled ahead of time by this process


def precompile(base: dict, variant: dict) -> None:
    """With the environment variable WARP_FILAMENT_AOT_ARCH set to a CUDA architecture (90 for
    H100/H200), compile the kernels of ``variant`` (keywords of ``kernels.build``, as this device
    runs them) and of the variant a CUDA device would run for the same ``base`` (n, precision,
    solver and switches: ``variants.choose("auto")``) ahead of time for that GPU, as cubin and PTX,
    into a kernel-cache tree under WARP_FILAMENT_AOT_DIR (default .aotcache), which a GPU machine
    that should not compile (a cluster node, a container) then loads instead of compiling (25-35 s
    per module).  Does nothing when the variable is unset."""
    arch = os.environ.get(AOT_ARCH_ENV)
    key = (arch, tuple(sorted(variant.items())))
    if not arch or key in _precompiled:
        return
    _precompiled.add(key)
    on = {k: v for k, v in base.items() if k not in ("n", "precision", "solver", "reuse_jacobian", "closed_jacobian")}
    cuda = variants.choose("auto", device="cuda", n=base["n"], precision=base["precision"], solver=base["solver"],
                           on=on)
    cuda_variant = {**base, **variants.build_keywords(cuda, base["precision"] == "float64"), "block": 0}
    modules = []
    for v in (variant, cuda_variant):
        k = K.build(**v)
        modules += [m for m in (k.init.module, k.advance.module, k.record.module) if m not in modules]
        if v.get("solve_precision"):            # the float64 solve through the singular start
            k = K.build(**{key: val for key, val in v.items() if key != "solve_precision"})
            modules += [m for m in (k.advance.module,) if m not in modules]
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


def simulate(theta0: np.ndarray, x1: np.ndarray, params: RunParams, *, numerics: Numerics | None = None,
             physics: Physics | None = None, save: SaveAt | None = None, kernel: Kernel | None = None,
             device: str | None = None, progress=None) -> BatchResult:
    """Integrate a batch.  theta0: (runs, N) segment angles at t = 0 (rad); x1: (runs, 2) proximal end
    (L); params: the per-run physics (``options.RunParams``: Bu, a, C, gamma, t_final, seeds);
    numerics, physics, save, kernel: the typed options of ``options`` (None: their defaults).  All
    runs share the grid in tau / t_final.  Every field is checked first (``validate.simulate_args``:
    SceneError naming the field) and the batch's memory (``validate.check_memory``) before anything
    is allocated; a batch larger than the device's budget runs as sub-batches on the same grid (the
    same numbers).  progress(done, total) is called after each launch, in filament-steps of the
    batch.  Returns a BatchResult; ``info["variant"]`` names the kernel that ran (``variants``)."""
    check_device_and_progress(device, progress, "simulate")
    b = validate.simulate_args(theta0, x1, params, numerics or Numerics(), physics or Physics(), save or SaveAt(),
                               kernel or Kernel())
    device = pick_device(device)
    runs, n = b.theta0.shape
    nm, ph, sv, kn = b.numerics, b.physics, b.save, b.kernel
    validate.check_memory(runs, n, validate.record_count(sv.times, sv.log_times) + 1, nm.steps, precision=nm.precision,
                          solver=nm.solver, contact=ph.contact is not None, device=device,
                          device_budget=memory_budget(device) if kn.max_bytes is None else None)
    mixed = nm.precision == "mixed"              # float64 through the singular start, float32 after
    first_precision = "float64" if mixed else nm.precision
    newton_rtol = RTOL[first_precision] if nm.newton_rtol is None else nm.newton_rtol
    switches = effects.switches(**{**ph.__dict__, "forces": sv.forces})
    first_step = nm.first_step
    if first_step is None:
        first_step = auto_first_step(b.theta0, b.per_run["bu"], b.per_run["t_final"])
    m = nm.growth_m if nm.growth_m is not None else schemes.SCHEMES[nm.scheme].growth_m
    grid = run_grid(nm.steps, first_step, m, sv.times)
    cder, cpred, order = schemes.tables(nm.scheme, grid)
    cpx, npred = schemes.predictor(nm.scheme, grid, nm.predictor_extra)
    user, rec, settle_slot, user_slots, back = record_plan(grid, sv)

    def kernels(prec, solve32=False):
        """The kernels of this batch in precision ``prec`` (``variants.choose``) and their name."""
        name = variants.choose(kn.variant, device=device, n=n, precision=prec, solver=nm.solver, on=switches)
        base = dict(n=n, precision=prec, reuse_jacobian=bool(nm.reuse_jacobian),
                    closed_jacobian=bool(kn.closed_jacobian), solver=nm.solver, **switches)
        variant = {**base, **variants.build_keywords(name, solve32), "block": int(kn.block_dim or 0)
                   if name == "onchip" else 0}
        precompile(base, variant)
        kk = K.build(**variant)
        if name == "onchip" and kk.storage != "shared":     # no block fits: the builder's global fused kernel
            name = "global"
        return kk, name

    k, name = kernels(first_precision)
    solve32 = kn.solve32 if kn.solve32 is not None else True
    after, k_after = None, None
    if mixed:                                 # the switch: the first grid point at or after tau_switch
        k_after = kernels("float32")[0]
    elif solve32 and nm.precision == "float64" and k.storage == "shared":
        k_after = kernels("float64", solve32=True)[0]       # float64 linear algebra through the singular start
    if k_after is not None:
        sw = int(np.searchsorted(grid, nm.mixed_switch, side="left"))
        if not 0 < sw < len(grid) - 1:
            raise validate.SceneError(f"simulate: mixed_switch = {nm.mixed_switch!r} must lie inside the run "
                                      f"(0, 1) of rescaled time, past the first step")
        rtol_after = newton_rtol           # the float32 solve: the same tolerance
        if mixed:
            rtol_after = RTOL["float32"] if nm.mixed_newton_rtol is None else nm.mixed_newton_rtol
        after = dict(k=k_after, step=sw, newton_rtol=rtol_after, block_dim=int(k_after.block or kn.block_dim or 256))
    block_dim = k.block or kn.block_dim or 256
    tables = dict(grid=grid, cder=cder, cpred=cpred, cpx=cpx, order=order, npred=npred, rec=rec, back=back,
                  dsp=drive.displacement(ph.protocol, ph.protocol_time, grid),
                  spd=drive.speed(ph.protocol, ph.protocol_time, grid),
                  effects=effects.pack(**ph.__dict__), block_dim=int(block_dim), max_newton=nm.max_newton,
                  newton_rtol=newton_rtol, newton_keep=nm.newton_keep, newton_test=nm.newton_test)
    budget = memory_budget(device) if kn.max_bytes is None else int(kn.max_bytes)
    fit = max(1, budget // bytes_per_run(n, len(rec), first_precision, nm.solver, switches["contact"]))
    parts = []
    for lo in range(0, runs, fit):
        sl = slice(lo, min(lo + fit, runs))
        parts.append(_run_batch(k, device, first_precision, nm.solver, tables, b.theta0[sl], b.x1[sl],
                                {key: v[sl] for key, v in b.per_run.items()}, b.seeds[sl],
                                sub_progress(progress, sl, runs), kn.chunk_steps, after=after))
    info = {"steps_total": len(grid) - 1, "scheme": nm.scheme, "precision": nm.precision, "solver": nm.solver,
            "protocol": ph.protocol, "ends": ph.ends, "first_step": first_step, "growth_m": m,
            "contact": None if ph.contact is None else [float(v) for v in ph.contact],
            "variant": name, "fused": name in ("onchip", "global"), "storage": k.storage, "block_dim": int(block_dim),
            "solve_precision": getattr(k, "solve_precision", nm.precision), "newton_test": nm.newton_test,
            "predictor_extra": predictor_used(k, nm.predictor_extra)}
    if after is not None:
        info["predictor_extra_after"] = predictor_used(after["k"], nm.predictor_extra)
        info.update(mixed_switch_step=after["step"], mixed_switch_tau=float(grid[after["step"]]),
                    storage_after=after["k"].storage, solve_precision_after=after["k"].solve_precision)
    if len(parts) > 1:
        info.update(sub_batches=len(parts), runs_per_sub_batch=fit)
    q, f, st, nmax = parts[0][:4] if len(parts) == 1 else (np.concatenate([p[i] for p in parts]) for i in range(4))
    settle_q = q[:, int(np.searchsorted(back, settle_slot))].copy()     # q holds the records ``back``
    sel = np.searchsorted(back, user_slots)
    if not np.array_equal(sel, np.arange(q.shape[1])):      # the settle state is no user record
        q, f = q[:, sel], f[:, sel]
    tau = grid[user]
    info["settle_tau"] = float(grid[rec[settle_slot]])
    return BatchResult(tau=tau, t=b.per_run["t_final"][:, None] * tau[None, :], q=q, forces=f, status=st,
                       newton_max=nmax, grid=grid, wall_s=sum(p[4] for p in parts), device=device, info=info,
                       settle_q=settle_q, settle_tau=float(grid[rec[settle_slot]]))


def record_plan(grid: np.ndarray, save: SaveAt) -> tuple:
    """(the user's record grid indices, every recorded grid index (``with_settle_step``), the settle
    state's slot, the user records' slots, the slots that come back to the host): every record is
    taken on the device; with ``save.keep = "final"`` the last user record and the settle state
    come back."""
    user = record_steps(grid, save.times, save.log_times)
    rec, settle_slot, user_slots = with_settle_step(grid, user)
    if save.keep == "final":
        user, user_slots = user[-1:], user_slots[-1:]
    back = np.arange(len(rec)) if save.keep == "all" else np.union1d(user_slots, [settle_slot])
    return user, rec, settle_slot, user_slots, back


def with_settle_step(grid: np.ndarray, user: np.ndarray, settle_tau: float = SETTLE_TAU):
    """(every recorded grid index (sorted), the slot of the settle state in it, the slots of the
    user's records ``user``): the engine records the settle time ``settle_tau`` (a grid point:
    ``grid.run_grid``) besides the user's records, in the same pass; where it is
    one of the user's records it is recorded once."""
    i = int(np.argmin(np.abs(grid - settle_tau)))
    if abs(grid[i] - settle_tau) > 1e-12:
        raise ValueError(f"settle time {settle_tau} is not a grid point (make_grid(points=...))")
    rec = np.union1d(user, [i])
    return rec, int(np.searchsorted(rec, i)), np.searchsorted(rec, user)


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

        def newton_pack(d, rtol):
            """The Newton controls of the launches of the arrays d (one per precision phase)."""
            return K.fill(d["pk"].Newton, max_newton=int(tb["max_newton"]), rtol=float(rtol),
                          rate_test=validate.NEWTON_TESTS.index(tb["newton_test"]), keep=float(tb["newton_keep"]))

        cur = alloc(k)
        cur["th"].assign(cur["arr"](theta0.T))
        kk, rtol, bdim = k, tb["newton_rtol"], tb["block_dim"]
        nw = newton_pack(cur, rtol)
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
                    nw = newton_pack(cur, rtol)
                    phases.append((cur, []))
                    switch = None
                end = min(int(rec[j]), begin + chunk_steps)
                if switch is not None and begin < switch < end:
                    end = switch
                wp.launch(kk.advance, dim=runs, block_dim=bdim, inputs=[begin, end] + packs(cur) + [nw])
                begin = end
                if progress is not None:
                    wp.synchronize_device(device)
                    progress(end, total)
            do_record(j, rec[j])
        wp.synchronize_device(device)
        wall = time.perf_counter() - t_start
        return (*_records_to_host(phases, runs, tb["back"], M), cur["status"].numpy(), cur["iters"].numpy(), wall)


def _records_to_host(phases, runs: int, back: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(q (runs, len(back), m), forces (runs, len(back), 4)): the record slots ``back`` (sorted) as
    float64 host arrays, from the record arrays of each precision phase [(arrays, slots it filled)].
    One phase that filled every slot, all wanted: its arrays come over as they are (one copy from
    the device; none on the CPU, where the view keeps them alive); else slot by slot."""
    d = phases[0][0]
    if len(phases) == 1 and len(back) == d["q_out"].shape[1]:
        return tuple(np.asarray(d[key].numpy(), dtype=np.float64) for key in ("q_out", "f_out"))
    q, f = np.empty((runs, len(back), m)), np.empty((runs, len(back), 4))
    for d, slots in phases:
        if len(back) == d["q_out"].shape[1]:
            q[:, slots] = d["q_out"].numpy()[:, slots]
            f[:, slots] = d["f_out"].numpy()[:, slots]
            continue
        for k, j in enumerate(back):
            if int(j) in slots:                  # a gather on the device, one record to the host
                q[:, k] = d["q_out"][:, int(j)].numpy()
                f[:, k] = d["f_out"][:, int(j)].numpy()
    return q, f
