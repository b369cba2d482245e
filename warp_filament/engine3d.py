"""Time stepping of 3D filaments on the device (docs/model3d.md): allocate a batch, launch the
kernels of warp_filament/kernels/rod3d.py chunk by chunk, collect the records.

``simulate3d`` is the entry point.  The grid, the BDF tables, the record times, the automatic first
step, device choice and the status codes are the 2D engine's (imported from engine.py, grid.py,
schemes.py), so a 3D batch runs on the same time grid as a 2D one.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import numpy as np
import warp as wp

from . import schemes
from .engine import (AOT_ARCH_ENV, STATUS_MESSAGES, auto_first_step, compile_aot, memory_budget, pick_device,
                     record_plan, sub_progress)
from .grid import run_grid
from .kernels import rod3d as K3
from .engine_args import simulate3d_args
from .options import DEFAULT_SPIN_DRAG, Kernel, Numerics, Physics, Rod, RunParams, SaveAt
from .validate import NEWTON_TESTS, check_memory, first_step_floor_rule, record_count

__all__ = ["BatchResult3D", "simulate3d", "start_quaternions", "STATUS_MESSAGES3D", "DEFAULT_SPIN_DRAG"]

# Kernel.solve32 None: the chain's elimination in the state's precision.  The float32 elimination
# changes no class of 4000 statistics runs, but under the default (carried) Newton test it moves one of
# the 24 3D accuracy scenes by 1.1e-9 L, over the 1e-9 L rule a default variant keeps
# (docs/performance.md, "3D filaments against 2D"); it stays an option.
SOLVE32_DEFAULT = False

STATUS_MESSAGES3D = {**STATUS_MESSAGES, K3.STATUS_FOLDED: (
    "Newton did not converge with a joint folded past 1.8 pi (two links wound back on each other: the "
    "joint rotation's continued branch ends at 2 pi; use more links)")}


@dataclass
class BatchResult3D:
    """Records of one 3D batch.  Shapes: tau (n_times,); t (runs, n_times) in tau units of the model
    (t_final tau); p (runs, n_times, N, 4) link quaternions (w, x, y, z) of P_i = R_i R_0^T;
    nodes (runs, n_times, N+1, 3); d1 (runs, n_times, N, 3) the frame vector d1 = P e_y of each link;
    forces (runs, n_times, 6) = (f_0, f_N); status (runs,) codes (engine.STATUS_MESSAGES);
    newton_max (runs,) worst Newton count; grid (steps+1,) tau grid; settle_nodes (runs, N+1, 3) the
    nodes at the settle time settle_tau (``classify.SETTLE_TAU``, a grid point), recorded whatever
    records are kept: the 3D classes are those of (settle state, final record), as in 2D."""
    tau: np.ndarray
    t: np.ndarray
    p: np.ndarray
    nodes: np.ndarray
    d1: np.ndarray
    forces: np.ndarray
    status: np.ndarray
    newton_max: np.ndarray
    grid: np.ndarray
    wall_s: float
    device: str
    info: dict = field(default_factory=dict)
    settle_nodes: np.ndarray | None = None
    settle_tau: float | None = None


def start_quaternions(alpha: np.ndarray, beta: np.ndarray | None = None) -> np.ndarray:
    """(runs, N, 4) link quaternions from joint angles (runs, N): P_1 = exp((0, beta_1, alpha_1)),
    P_j = P_{j-1} exp((0, beta_j, alpha_j)) in the P-body axes (t, d1, d2) of link j-1; alpha bends
    in the x-y plane, beta out of it.  beta None or 0: the planar filament theta_j = alpha_1 + ... + alpha_j,
    p_j = (cos theta_j/2, 0, 0, sin theta_j/2)."""
    alpha = np.atleast_2d(np.asarray(alpha, dtype=np.float64))
    beta = np.zeros_like(alpha) if beta is None else np.atleast_2d(np.asarray(beta, dtype=np.float64))
    runs, n = alpha.shape
    ang = np.sqrt(alpha**2 + beta**2)
    half = 0.5 * ang
    s = np.where(ang > 1e-8, np.sin(half) / np.where(ang > 0, ang, 1.0), 0.5)
    # joint quaternions (w, 0, s beta, s alpha); planar: (cos a/2, 0, 0, sin a/2) exactly
    jw, jy, jz = np.cos(half), s * beta, s * alpha
    planar = beta == 0.0
    jz = np.where(planar, np.sin(0.5 * alpha), jz)
    jw = np.where(planar, np.cos(0.5 * alpha), jw)
    p = np.empty((runs, n, 4))
    cur = np.zeros((runs, 4))
    cur[:, 0] = 1.0
    for j in range(n):
        w, x, y, z = cur.T
        bw, by, bz = jw[:, j], jy[:, j], jz[:, j]
        cur = np.stack([w * bw - y * by - z * bz, x * bw + y * bz - z * by,
                        w * by - x * bz + y * bw, w * bz + x * by + z * bw], axis=1)
        p[:, j] = cur
    if np.all(planar):                 # planar start: the link angles directly, as the 2D engine holds them
        th = np.cumsum(alpha, axis=1)
        p[..., 0], p[..., 1], p[..., 2], p[..., 3] = np.cos(0.5 * th), 0.0, 0.0, np.sin(0.5 * th)
    return p


def gaussian_start(n: int, seed: int = 1, var: float = 1e-14, var_z: float | None = None):
    """One run's paper-style noisy start: (p0 (1, n, 4) quaternions, alpha (1, n) in-plane joint angles),
    joint angles Normal(0, var) in the plane and Normal(0, var_z) out of it (None: var; 0: planar),
    from ``numpy.random.default_rng(seed)`` (checks and benches; scenes use ``scene.initial_states3d``)."""
    rng = np.random.default_rng(seed)
    alpha = rng.normal(0.0, np.sqrt(var), n)[None]
    vz = var if var_z is None else var_z
    beta = rng.normal(0.0, np.sqrt(vz), n)[None] if vz > 0 else np.zeros((1, n))
    return start_quaternions(alpha, beta), alpha


def bytes_per_run3d(n: int, n_records: int, precision: str = "float64", solver: str = "chain",
                    held: bool = False, solve32: bool = False) -> int:
    """Device memory one 3D run needs (bytes): state, history rings, per-link scratch, the chain's
    3x3 factors (or the dense matrix and pivots; with solve32 also their float32 copies) and the
    records, as ``simulate3d`` allocates them."""
    m = K3.unknowns(n, held)
    factors = 30 * n + (6 * n if held else 6)
    words = 4 * n * (1 + K3.HISTORY) + 6 * K3.HISTORY + 3 + 21 * n + 3 * (n + 1) + 2 * m + 11
    words += m * m if solver == "dense" else factors
    words += n_records * (4 * n + 3 * (n + 1) + 3 * n + 6)
    f32 = factors if solve32 else 0
    return words * (8 if precision == "float64" else 4) + 4 * (2 + (m if solver == "dense" else 0) + f32)


def precompile3d(k) -> None:
    """With WARP_FILAMENT_AOT_ARCH set, compile the 3D kernels ``k`` (``kernels.rod3d.build``) ahead of
    time for that GPU (``engine.precompile`` for 2D)."""
    arch = os.environ.get(AOT_ARCH_ENV)
    if arch:
        compile_aot(k.modules, arch)


def simulate3d(p0: np.ndarray, x1: np.ndarray, params: RunParams, *, numerics: Numerics | None = None,
               physics: Physics | None = None, save: SaveAt | None = None, kernel: Kernel | None = None,
               rod: Rod | None = None, device: str | None = None, progress=None) -> BatchResult3D:
    """Integrate a batch of 3D filaments, with the typed options of ``engine.simulate`` (``options``;
    None: the defaults).  p0: (runs, N, 4) link quaternions at t = 0 (``start_quaternions``); x1:
    (runs, 3) proximal end; params (``RunParams``): bu, a, clamp (C), gamma, t_final (default 0.9 / Bu),
    scalars or (runs,) arrays, no seeds; rod (``Rod``): twist_ratio, spin_drag (zeta), end_moment (M,
    free twist only), scalars or (runs,) arrays, and twist_bc "free" or "held" (the batch's).
    numerics: the grid (steps, first_step, growth_m), scheme, precision (float64 | float32) and Newton
    settings (max_newton, newton_rtol, newton_keep, reuse_jacobian) mean what they mean in
    ``engine.simulate``; first_step None: the 2D rule on the shortening the start holds; solver
    "chain" (O(N) 3x3-block elimination, full Newton) or "dense" (LU with pivoting, O(N^3), simplified
    Newton with reuse_jacobian).  save: times, log_times, forces.  physics: clamp_on (None: on where
    any C != 0).  kernel: chunk_steps; run_fastest, the memory order of the per-run scratch, run index
    fastest (None: on CUDA, coalesced across threads) or slowest (the CPU default: one thread walks its
    run's data contiguously); the numbers do not depend on it (tests run the CUDA order on the CPU);
    max_bytes: device memory the batch may use (default 80 % of the free memory,
    ``engine.memory_budget``); a larger batch runs as consecutive sub-batches on the same grid (the
    same numbers: runs are independent).  newton_test: the 2D names and default (``engine_args.default_newton_test``).
    The 2D-only fields (effects, the predictor's extra points, kernel variants)
    must keep their defaults.  Every argument is checked first, with the scene's keys in the messages
    (``engine_args.simulate3d_args``: SceneError naming the field), and the batch's host and device
    memory (``validate.check_memory``, dimension 3) before anything is allocated.  Returns a
    BatchResult3D."""
    numerics = Numerics() if numerics is None else numerics
    physics = Physics() if physics is None else physics
    save = SaveAt() if save is None else save
    kernel = Kernel() if kernel is None else kernel
    rod = Rod() if rod is None else rod
    given_p0 = p0                            # for sub-batches (below)
    b = simulate3d_args(p0, x1, params, numerics, physics, save, kernel, rod, device, progress)
    p0, x1, per = b.p0, b.x1, b.per_run
    runs, n, _ = p0.shape
    twist_bc, solver, precision, scheme = b.twist_bc, b.solver, b.precision, b.scheme
    steps, first_step, n_times, log_times = b.steps, b.first_step, b.n_times, b.log_times
    max_newton, newton_rtol, newton_keep, clamp_on = b.max_newton, b.newton_rtol, b.newton_keep, b.clamp_on
    forces, reuse_jacobian, chunk_steps, run_fastest = b.forces, b.reuse_jacobian, b.chunk_steps, b.run_fastest
    solve32 = b.solve32 if b.solve32 is not None else SOLVE32_DEFAULT and solver == "chain" and precision == "float64"
    block_dim = 256 if b.block_dim is None else b.block_dim
    max_bytes = b.max_bytes
    moment = bool(np.any(per["end_moment"] != 0.0))
    held = twist_bc == "held"
    if clamp_on is None:
        clamp_on = bool(np.any(per["clamp"] != 0.0))
    device = pick_device(device)
    check_memory(runs, n, record_count(n_times, log_times) + 1, steps, precision=precision, solver=solver,
                 device=device, device_budget=memory_budget(device) if max_bytes is None else None, dimension=3,
                 held=held, solve32=solve32)
    if newton_rtol is None:
        newton_rtol = 1e-10 if precision == "float64" else 1e-5
    if first_step is None:
        eq = 2.0 * np.arcsin(np.sqrt(np.clip(p0[..., 2] ** 2 + p0[..., 3] ** 2, 0.0, 1.0)))   # same shortening
        first_step = auto_first_step(eq, per["bu"], per["t_final"])
        first_step_floor_rule(first_step, scheme=scheme, predictor_extra=0, key="simulate3d: p0",
                              why=" (no first_step given: the automatic one from the start's shortening)")
    m = b.growth_m
    grid = run_grid(steps, first_step, m, n_times)
    cder, cpred, order = schemes.tables(scheme, grid)
    user, rec, settle_slot, user_slots, _ = record_plan(grid, SaveAt(times=n_times, log_times=log_times, keep=b.keep))
    # solve32: the float64 elimination through the singular start, float32 from tau = mixed_switch on
    switch = int(np.searchsorted(grid, b.mixed_switch, side="left")) if solve32 else len(grid)
    budget = memory_budget(device) if max_bytes is None else int(max_bytes)
    fit = max(1, budget // bytes_per_run3d(n, len(rec), precision, solver, held, solve32))
    if runs > fit:                           # consecutive sub-batches on the batch's grid
        parts = []
        for lo in range(0, runs, fit):
            sl = slice(lo, min(lo + fit, runs))
            parts.append(simulate3d(
                np.asarray(given_p0, np.float64)[sl], x1[sl],
                RunParams(**{key: per[key][sl] for key in ("bu", "a", "clamp", "gamma", "t_final")}),
                numerics=replace(numerics, first_step=first_step), physics=replace(physics, clamp_on=clamp_on),
                save=save, kernel=replace(kernel, max_bytes=1 << 62),
                rod=replace(rod, **{key: per[key][sl] for key in ("twist_ratio", "spin_drag", "end_moment")}),
                device=device, progress=sub_progress(progress, sl, runs)))
        cat = {key: np.concatenate([getattr(r, key) for r in parts])
               for key in ("t", "p", "nodes", "d1", "forces", "status", "newton_max", "settle_nodes")}
        info = {**parts[0].info, "sub_batches": len(parts), "runs_per_sub_batch": fit}
        return BatchResult3D(tau=parts[0].tau, grid=grid, wall_s=sum(r.wall_s for r in parts), device=device,
                             info=info, settle_tau=parts[0].settle_tau, **cat)
    k = K3.build(n, precision, clamp=bool(clamp_on), held=held, moment=moment, forces=bool(forces),
                 reuse_jacobian=bool(reuse_jacobian), solver=solver, solve32=bool(solve32))
    precompile3d(k)
    pk = k.packs
    M = k.unknowns
    S = k.scalar
    npdt = np.float64 if precision == "float64" else np.float32
    with wp.ScopedDevice(device):
        gpu = wp.get_device(device).is_cuda if run_fastest is None else bool(run_fastest)

        def arr(x, dtype=S):
            return wp.array(np.ascontiguousarray(x, dtype=npdt), dtype=dtype)

        def scratch(*shape, dtype=S):
            """[..., run] work array: run index fastest on CUDA (coalesced), slowest on the CPU."""
            if gpu:
                return wp.zeros(shape, dtype=dtype)
            z = wp.zeros((shape[-1],) + shape[:-1], dtype=dtype)
            return z.transpose(tuple(range(1, len(shape))) + (0,))

        V3, V4 = k.vec3, k.vec4
        st = dict(pq=scratch(n, runs, dtype=V4), hist=scratch(K3.HISTORY, n, runs, dtype=V4),
                  lamh=scratch(K3.HISTORY, runs, dtype=V3), muh=scratch(K3.HISTORY, runs, dtype=V3),
                  g0=wp.zeros(runs, dtype=V3), status=wp.zeros(runs, dtype=int), iters=wp.zeros(runs, dtype=int))
        st["pq"].assign(arr(p0.transpose(1, 0, 2), dtype=V4))
        dense = solver == "dense"
        nc, rc = (1, 1) if dense else (n, runs)          # the chain's factors
        hc, hr = (nc, rc) if held else (1, 1)
        sc = dict(bv=scratch(n, runs, dtype=V3), om=scratch(n, runs, dtype=V3), tg=scratch(n, runs, dtype=V3),
                  vel=scratch(n + 1, runs, dtype=V3), sfn=scratch(n, runs, dtype=V3), lev=scratch(n, runs, dtype=V3),
                  phw=scratch(n, runs, dtype=V3), psp=scratch(n, runs, dtype=V3), res=scratch(M, runs),
                  x=scratch(M, runs), jac=scratch(M, M, runs) if dense else scratch(1, 1, 1),
                  piv=scratch(M, runs, dtype=int) if dense else scratch(1, 1, dtype=int),
                  kv=scratch(nc, rc, dtype=k.mat33), km=scratch(nc, rc, dtype=k.mat33), kl=scratch(nc, rc, dtype=k.mat33),
                  kc=scratch(nc, rc, dtype=V3), k0=scratch(hc, hr, dtype=V3), kn=scratch(hc, hr, dtype=V3))
        n32, r32 = (nc, rc) if solve32 else (1, 1)            # the float32 factors of advance32
        h32, s32 = (n32, r32) if held else (1, 1)
        sc.update(kv32=scratch(n32, r32, dtype=wp.mat33f), km32=scratch(n32, r32, dtype=wp.mat33f),
                  kl32=scratch(n32, r32, dtype=wp.mat33f), kc32=scratch(n32, r32, dtype=wp.vec3f),
                  k032=scratch(h32, s32, dtype=wp.vec3f), kn32=scratch(h32, s32, dtype=wp.vec3f))
        par = {key: arr(v) for key, v in per.items()}
        nrec = len(rec)
        out = dict(p_out=wp.zeros((runs, nrec, n), dtype=V4), x_out=wp.zeros((runs, nrec, n + 1), dtype=V3),
                   d1_out=wp.zeros((runs, nrec, n), dtype=V3), f_out=wp.zeros((runs, 6 * nrec), dtype=S))
        grid_s = K3.fill(pk.Grid3, tau=arr(grid), cder=arr(cder), cpred=arr(cpred), order=wp.array(order, dtype=int))
        runs_s = K3.fill(pk.Runs3, bu=par["bu"], a=par["a"], cc=par["clamp"], gam=par["gamma"],
                         zeta=par["spin_drag"], tr=par["twist_ratio"], em=par["end_moment"], tfin=par["t_final"],
                         x1=arr(x1, dtype=V3))
        state_s, scratch_s, out_s = K3.fill(pk.State3, **st), K3.fill(pk.Scratch3, **sc), K3.fill(pk.Records3, **out)
        newton_s = K3.fill(pk.Newton, max_newton=int(max_newton), rtol=float(newton_rtol), keep=float(newton_keep),
                           rate_test=NEWTON_TESTS.index(b.newton_test))
        t0 = time.perf_counter()
        wp.launch(k.init, dim=runs, inputs=[runs_s, state_s, scratch_s])

        def do_record(j, step):
            wp.launch(k.record, dim=runs, inputs=[int(step), int(j), grid_s, runs_s, state_s, scratch_s, out_s])

        do_record(0, 0)
        total = int(rec[-1])
        for j in range(1, nrec):
            begin = int(rec[j - 1])
            while begin < rec[j]:
                end = min(int(rec[j]), begin + chunk_steps)
                if begin < switch < end:
                    end = switch
                adv = k.advance32 if solve32 and begin >= switch else k.advance
                wp.launch(adv, dim=runs, block_dim=block_dim,
                          inputs=[begin, end, grid_s, runs_s, state_s, scratch_s, newton_s])
                begin = end
                if progress is not None:
                    wp.synchronize_device(device)
                    progress(end, total)
            do_record(j, rec[j])
        wp.synchronize_device(device)
        wall = time.perf_counter() - t0
        out = dict(p=out["p_out"].numpy().astype(np.float64), nodes=out["x_out"].numpy().astype(np.float64),
                   d1=out["d1_out"].numpy().astype(np.float64),
                   forces=out["f_out"].numpy().astype(np.float64).reshape(runs, nrec, 6),
                   status=st["status"].numpy(), newton_max=st["iters"].numpy())
    out["settle_nodes"] = out["nodes"][:, settle_slot].copy()
    for key in ("p", "nodes", "d1", "forces"):
        out[key] = out[key][:, user_slots]
    tau = grid[user]
    info = {"dimension": 3, "steps_total": len(grid) - 1, "scheme": scheme, "precision": precision,
            "solver": solver, "twist_bc": twist_bc, "first_step": first_step, "growth_m": m,
            "newton_rtol": newton_rtol, "unknowns": M, "settle_tau": float(grid[rec[settle_slot]]),
            "solve32": bool(solve32), "block_dim": int(block_dim), "newton_test": b.newton_test}
    return BatchResult3D(tau=tau, t=per["t_final"][:, None] * tau[None, :], grid=grid, wall_s=wall,
                         device=device, info=info, settle_tau=float(grid[rec[settle_slot]]), **out)
