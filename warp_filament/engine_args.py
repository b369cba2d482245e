"""The checks of the engine's arguments: ``engine.simulate``'s per-run arrays and typed options
(``options``) and ``engine3d.simulate3d``'s arrays and keywords, with the scene's rules and messages
(``validate``: one home for each rule, this module applies them to an engine call), and the device
and progress arguments of both (``check_device_and_progress``).  ``simulate_args`` and
``simulate3d_args`` return everything converted; SceneError (a ValueError) names the field otherwise.
"""
from __future__ import annotations

import math

import numpy as np

from .drive import PROTOCOLS
from .effects import SOLVERS, switches
from .effects import params as effect_params
from .schemes import PREDICTOR_EXTRA, SCHEMES, max_predictor_extra
from .validate import (ENDS, KEEP, MAX_SEGMENTS, NEWTON_TESTS, PRECISIONS, SCHEME_NAMES, SceneError, choice,
                       effect_rules, first_step_floor_rule, flag, grid_rules, integer, number, reach_rule)


def array(key: str, value, shape: tuple, *, dtype=np.float64) -> np.ndarray:
    """A real array of exactly ``shape`` (None entries: any length), converted to ``dtype``."""
    try:
        arr = np.asarray(value)
    except Exception as e:          # ragged lists and the like
        raise SceneError(f"{key} must be an array of shape {_shape_str(shape)}: {e}".splitlines()[0]) from None
    if arr.dtype.kind not in "iuf" or arr.dtype == object:
        raise SceneError(f"{key} must be an array of real numbers, got dtype {arr.dtype}")
    if arr.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, arr.shape)):
        raise SceneError(f"{key} must have shape {_shape_str(shape)}, got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=dtype)


def _shape_str(shape):
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def per_run(key: str, value, runs: int, *, lo=None, hi=None, lo_open: bool = False, equal=None) -> np.ndarray:
    """A scalar or (runs,) real array -> (runs,) float64, every entry finite and in range; the message
    names the key and the first bad run.  ``equal``: every entry must equal this value."""
    arr = np.asarray(value) if not isinstance(value, (list, tuple)) else _ragged_safe(key, value)
    if arr.dtype.kind not in "iuf":
        raise SceneError(f"{key} must be a number or an array of {runs} numbers (one per run), got "
                         f"{_short(value)}")
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] != runs):
        raise SceneError(f"{key} must be a number or an array of shape ({runs},) (one per run), got shape {arr.shape}")
    arr = np.broadcast_to(arr.astype(np.float64), (runs,)).copy()
    for i in _first_bad(arr, lo, hi, lo_open, equal):
        v = float(arr[i])
        where = f" (run {i})" if np.ndim(value) else ""
        if not math.isfinite(v):
            raise SceneError(f"{key} must be finite, got {v!r}{where}")
        if equal is not None:
            raise SceneError(f"{key} must be {equal}, got {v!r}{where}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise SceneError(f"{key} must be {'>' if lo_open else '>='} {lo}, got {v!r}{where}")
        raise SceneError(f"{key} must be <= {hi}, got {v!r}{where}")
    return arr


def _ragged_safe(key, value):
    try:
        return np.asarray(value)
    except Exception:
        raise SceneError(f"{key} must be a number or a flat array of numbers, got {_short(value)}") from None


def _short(value, n=60):
    s = repr(value)
    return s if len(s) <= n else s[:n] + "..."


def _first_bad(arr, lo, hi, lo_open, equal):
    ok = np.isfinite(arr)
    if equal is not None:
        ok &= arr == equal
    if lo is not None:
        ok &= (arr > lo) if lo_open else (arr >= lo)
    if hi is not None:
        ok &= arr <= hi
    bad = np.flatnonzero(~ok)
    return bad[:1]


def simulate_args(theta0, x1, params, numerics, physics, save, kernel):
    """Check every argument of ``engine.simulate`` (same rules and messages as the scene's fields) and
    return them converted, as a namespace: theta0 (runs, N) float64 with N >= 3, x1 (runs, 2) float64,
    per_run {bu, a, clamp, gamma, t_final} (runs,) float64 (bu > 0 driven / = 0 free, a in [0, 1],
    C >= 0, gamma in (0, 100], t_final > 0, Bu t_final max D < 1), seeds (runs,) int64, and the
    option objects (``options``) with every field checked and converted: integer counts, names among
    the known schemes, solvers, precisions, protocols, ends, Newton tests and kernel variants, flow
    (2, 2) finite, kt >= 0, contact (range in (0, 1/N], strength > 0), body force (2,) finite, and
    the effect rules (``effect_rules``).

    NaN or Inf in theta0 / x1 is not refused: such a run is flagged by the engine (status 2) and its
    neighbours are untouched (per-run fault isolation)."""
    from types import SimpleNamespace

    from .options import Kernel, Numerics, Physics, RunParams, SaveAt

    for key, obj, cls in (("params", params, RunParams), ("numerics", numerics, Numerics),
                          ("physics", physics, Physics), ("save", save, SaveAt), ("kernel", kernel, Kernel)):
        if not isinstance(obj, cls):
            raise SceneError(f"simulate: {key} must be an options.{cls.__name__}, got {_short(obj)}")
    theta0 = array("simulate: theta0 (segment angles, runs x N)", theta0, (None, None))
    runs, n = theta0.shape
    if runs < 1:
        raise SceneError("ensemble.runs must be >= 1, got 0 (theta0 has no rows)")
    integer("ensemble.runs", runs, lo=1)
    number("filament.n_segments", n, lo=3, hi=MAX_SEGMENTS, integer=True)
    x1 = array("simulate: x1 (proximal end, runs x 2)", x1, (runs, 2))
    ph = _physics_args(physics, n)
    p = _per_run_args(params, runs, ph)
    if ph.clamp_on is None:                  # the clamp is compiled in where any run has C != 0
        ph = ph.__class__(**{**ph.__dict__, "clamp_on": bool(np.any(p["clamp"] != 0.0))})
    nm = _numerics_args(numerics, save, ph, kt=ph.kt)
    sv = save.__class__(times=nm.pop("times"), log_times=nm.pop("log_times"), forces=flag("output.forces", save.forces),
                        keep=choice("output.keep", save.keep, KEEP))
    nm = numerics.__class__(**nm)
    effect_rules(scheme=nm.scheme, solver=nm.solver, on=switches(**{**ph.__dict__, "clamp_on": False,
                                                                   "forces": sv.forces}))
    kn = _kernel_args(kernel)
    seeds = params.seeds
    if seeds is None:
        seeds = np.arange(runs)
    elif np.asarray(seeds).dtype.kind in "iu":
        seeds = array("simulate: params.seeds", seeds, (runs,), dtype=np.int64)
    else:
        seeds = _bad_seeds(seeds, runs)
    seeds = np.asarray(seeds, dtype=np.int64) % (2**31 - 1)
    return SimpleNamespace(theta0=theta0, x1=x1, per_run=p, seeds=seeds, numerics=nm, physics=ph, save=sv, kernel=kn)


def _per_run_args(params, runs: int, ph) -> dict:
    """The (runs,) float64 arrays of ``RunParams`` (Bu, a, C, gamma, t_final default 0.9 / Bu) and the reach rule."""
    if ph.ends == "free":
        p = {"bu": per_run("drive.bu", params.bu, runs, equal=0.0)}
    else:
        p = {"bu": per_run("drive.bu", params.bu, runs, lo=0.0, lo_open=True)}
    p["a"] = per_run("drive.a", 0.0 if params.a is None else params.a, runs, lo=0.0, hi=1.0)
    p["clamp"] = per_run("clamp.c", 0.0 if params.clamp is None else params.clamp, runs, lo=0.0)
    p["gamma"] = per_run("filament.gamma", params.gamma, runs, lo=0.0, lo_open=True, hi=100.0)
    if params.t_final is None:
        if ph.ends == "free":
            raise SceneError("drive.t_final is required with drive.ends = 'free' (there is no drive to set it)")
        p["t_final"] = 0.9 / p["bu"]
    else:
        p["t_final"] = per_run("drive.t_final", params.t_final, runs, lo=0.0, lo_open=True)
    reach_rule(p["bu"], p["t_final"], ph.protocol, ph.protocol_time)
    return p


def _physics_args(ph, n: int):
    """``options.Physics`` checked and converted: names, protocol_time, and each effect's own field by its
    registry check (``effects.Param.check``: flow, kt, contact, body force, ...)."""
    ends = choice("drive.ends", ph.ends, ENDS)
    protocol = choice("drive.protocol", ph.protocol, PROTOCOLS)
    protocol_time = ph.protocol_time
    if protocol != "constant" and protocol_time is None:
        raise SceneError(f"drive.protocol_time is required by drive.protocol = {protocol!r} "
                         "(a fraction of t_final in (0, 1])")
    if protocol_time is not None:
        protocol_time = number("drive.protocol_time", protocol_time, lo=0.0, lo_open=True, hi=1.0)
    own = {p.name: p.check(getattr(ph, p.name), n) for p in effect_params()}
    clamp_on = None if ph.clamp_on is None else flag("simulate: physics.clamp_on", ph.clamp_on)
    return ph.__class__(clamp_on=clamp_on, protocol=protocol, protocol_time=protocol_time, ends=ends, **own)


def _numerics_args(nm, save, ph, *, kt: float) -> dict:
    """``options.Numerics`` fields (and the record counts of ``SaveAt``) checked and converted, as a dict."""
    scheme = choice("integrator.scheme", nm.scheme, SCHEME_NAMES)
    solver = choice("integrator.solver", nm.solver, SOLVERS)
    precision = choice("integrator.precision", nm.precision, PRECISIONS)
    m = SCHEMES[scheme].growth_m if nm.growth_m is None else nm.growth_m
    steps, m, first_step, n_times, log_times = grid_rules(steps=nm.steps, growth_m=m, first_step=nm.first_step,
                                                          n_times=save.times, log_times=save.log_times)
    newton_rtol = nm.newton_rtol
    if newton_rtol is not None:
        newton_rtol = number("simulate: newton_rtol", newton_rtol, lo=0.0, lo_open=True, hi=1.0)
    mixed_rtol = nm.mixed_newton_rtol
    if mixed_rtol is not None:
        mixed_rtol = number("simulate: mixed_newton_rtol", mixed_rtol, lo=0.0, lo_open=True, hi=1.0)
    test = default_newton_test(solver) if nm.newton_test is None else nm.newton_test
    predictor_extra = nm.predictor_extra
    if predictor_extra is None:               # the engine's default, none with thermal noise
        predictor_extra = 0 if kt > 0 else PREDICTOR_EXTRA
    return dict(scheme=scheme, steps=steps, first_step=first_step, growth_m=None if nm.growth_m is None else m,
                precision=precision, solver=solver,
                max_newton=integer("integrator.max_newton", nm.max_newton, lo=1, hi=1000), newton_rtol=newton_rtol,
                newton_test=choice("integrator.newton_test", test, NEWTON_TESTS),
                predictor_extra=integer("integrator.predictor_extra", predictor_extra, lo=0,
                                        hi=max_predictor_extra(scheme)),
                reuse_jacobian=flag("simulate: reuse_jacobian", nm.reuse_jacobian),
                newton_keep=number("simulate: newton_keep", nm.newton_keep, lo=0.0, hi=1.0),
                mixed_switch=number("simulate: mixed_switch", nm.mixed_switch, lo=0.0, lo_open=True, hi=1.0,
                                    hi_open=True),
                mixed_newton_rtol=mixed_rtol, times=n_times, log_times=log_times)


def default_newton_test(solver: str) -> str:
    """The Newton acceptance test a batch takes unless told: "carried" (measured: the accuracy scenes
    within 1e-9 L of the update test and no class of the shape-statistics batch changed,
    docs/performance.md), "update" for the dense reference."""
    return "update" if solver == "dense" else "carried"


def _kernel_args(kn):
    """``options.Kernel`` checked and converted."""
    from .variants import VARIANTS

    if kn.run_fastest is not None:
        raise SceneError("simulate: kernel.run_fastest is an option of the 3D engine (engine3d.simulate3d); "
                         "the 2D kernels' memory order is the variant's (kernel.variant)")
    if kn.solve32 and kn.variant in ("global", "unfused"):
        raise SceneError(f"simulate: kernel.solve32 = True needs the on-chip kernel; kernel.variant = "
                         f"{kn.variant!r} has none (use variant 'auto' or 'onchip')")
    return kn.__class__(variant=choice("simulate: kernel.variant", kn.variant, VARIANTS),
                        solve32=None if kn.solve32 is None else flag("simulate: kernel.solve32", kn.solve32),
                        block_dim=None if kn.block_dim is None else integer("simulate: block_dim", kn.block_dim,
                                                                             lo=1, hi=1024),
                        chunk_steps=integer("simulate: chunk_steps", kn.chunk_steps, lo=1),
                        max_bytes=None if kn.max_bytes is None else number("simulate: max_bytes", kn.max_bytes,
                                                                           lo=1, hi=2**62, integer=True),
                        closed_jacobian=flag("simulate: closed_jacobian", kn.closed_jacobian))


def _bad_seeds(value, runs):
    arr = np.asarray(value)
    if arr.dtype.kind == "f" and arr.shape == (runs,) and np.all(np.isfinite(arr)) and np.all(arr == np.floor(arr)):
        return arr.astype(np.int64)
    raise SceneError(f"simulate: params.seeds must be {runs} integers (one per run), got dtype {arr.dtype} "
                     f"shape {arr.shape}")


def check_device_and_progress(device, progress, where: str = "simulate") -> None:
    """The engine's ``device`` and ``progress`` arguments: device None, 'cpu', 'cuda', 'cuda:i' (or
    'auto', ``engine.pick_device``'s word for None), progress None or a callable (done, total);
    SceneError naming the argument otherwise (not a traceback from deep inside the call)."""
    import re

    if device is not None and not (isinstance(device, str) and re.fullmatch(r"cpu|auto|cuda(:\d+)?", device)):
        raise SceneError(f"{where}: device must be None, 'cpu', 'cuda' or 'cuda:i', got {_short(device)}")
    if progress is not None and not callable(progress):
        raise SceneError(f"{where}: progress must be None or a callable progress(done, total), got {_short(progress)}")


def simulate3d_args(p0, x1, params, numerics, physics, save, kernel, rod, device, progress):
    """Check every argument of ``engine3d.simulate3d`` with the rules and messages of the scene's keys
    (the 2D engine's door, ``simulate_args``) and return them converted, as a namespace: p0 (runs, N, 4)
    unit quaternions (finite, |p| within 1e-6 of 1, normalised), N >= 3, x1 (runs, 3) finite; per
    {bu > 0, a in [0, 1], clamp (C) >= 0, gamma in (0, 100], t_final > 0 (default 0.9 / Bu) with
    Bu t_final max D < 1 (``RunParams``), twist_ratio > 0, spin_drag > 0, end_moment finite (free
    twist only) (``Rod``)} as (runs,) float64; the names (twist_bc, solver, precision
    float64/float32, scheme), the grid (``grid_rules``, a given first step above ``table_floor``),
    max_newton in [1, 1000], newton_rtol in (0, 1], newton_keep in [0, 1], newton_test (the 2D
    rule, ``default_newton_test``), the flags, chunk_steps
    >= 1, max_bytes, device and progress.  The option objects' fields that the 3D engine has no use
    for (2D effects, Newton tests, kernel variants, noise seeds) must keep their defaults."""
    from types import SimpleNamespace

    from .kernels import rod3d as K3
    from .options import Kernel, Numerics, Physics, Rod, RunParams, SaveAt

    check_device_and_progress(device, progress, "simulate3d")
    for key, obj, cls in (("params", params, RunParams), ("numerics", numerics, Numerics),
                          ("physics", physics, Physics), ("save", save, SaveAt), ("kernel", kernel, Kernel),
                          ("rod", rod, Rod)):
        if not isinstance(obj, cls):
            raise SceneError(f"simulate3d: {key} must be an options.{cls.__name__}, got {_short(obj)}")
    for key, obj, names in (("numerics", numerics, _NOT3D_NUMERICS), ("physics", physics, _NOT3D_PHYSICS),
                            ("kernel", kernel, _NOT3D_KERNEL)):
        default = obj.__class__()
        for name in names:
            if not _same(getattr(obj, name), getattr(default, name)):
                raise SceneError(f"simulate3d: {key}.{name} is not an option of the 3D engine (a 2D one); "
                                 f"leave it at its default {getattr(default, name)!r}")
    if params.seeds is not None:
        raise SceneError("simulate3d: params.seeds is not an option of the 3D engine (no thermal noise); "
                         "leave it None")
    p0 = array("simulate3d: p0 (link quaternions, runs x N x 4)", p0, (None, None, 4))
    runs, n, _ = p0.shape
    if runs < 1:
        raise SceneError("ensemble.runs must be >= 1, got 0 (p0 has no rows)")
    integer("ensemble.runs", runs, lo=1)
    number("filament.n_segments", n, lo=3, hi=MAX_SEGMENTS, integer=True)
    if not np.all(np.isfinite(p0)):
        raise SceneError("simulate3d: p0 contains NaN or Inf")
    nrm = np.linalg.norm(p0, axis=2, keepdims=True)
    if np.any(np.abs(nrm - 1.0) > 1e-6):
        raise SceneError("simulate3d: p0 must hold unit quaternions")
    x1 = array("simulate3d: x1 (proximal end, runs x 3)", x1, (runs, 3))
    if not np.all(np.isfinite(x1)):
        raise SceneError("simulate3d: x1 must be finite")
    twist_bc = choice("filament.twist_bc", rod.twist_bc, K3.TWIST_BCS)
    p = {"bu": per_run("drive.bu", params.bu, runs, lo=0.0, lo_open=True),
         "a": per_run("drive.a", 0.0 if params.a is None else params.a, runs, lo=0.0, hi=1.0),
         "clamp": per_run("clamp.c", 0.0 if params.clamp is None else params.clamp, runs, lo=0.0),
         "gamma": per_run("filament.gamma", params.gamma, runs, lo=0.0, lo_open=True, hi=100.0)}
    p["t_final"] = (0.9 / p["bu"] if params.t_final is None else
                    per_run("drive.t_final", params.t_final, runs, lo=0.0, lo_open=True))
    p.update({"twist_ratio": per_run("filament.twist_ratio", rod.twist_ratio, runs, lo=0.0, lo_open=True),
              "spin_drag": per_run("filament.spin_drag", rod.spin_drag, runs, lo=0.0, lo_open=True),
              "end_moment": per_run("filament.end_moment", rod.end_moment, runs)})
    reach_rule(p["bu"], p["t_final"], "constant", None)
    if twist_bc == "held" and np.any(p["end_moment"] != 0.0):
        raise SceneError("filament.end_moment needs filament.twist_bc = 'free' (a held end takes the moment)")
    nm = numerics
    solver = choice("integrator.solver", nm.solver, K3.SOLVERS)
    precision = choice("integrator.precision", nm.precision, ("float64", "float32"))
    scheme = choice("integrator.scheme", nm.scheme, SCHEME_NAMES)
    m = SCHEMES[scheme].growth_m if nm.growth_m is None else nm.growth_m
    steps, m, first_step, n_times, log_times = grid_rules(steps=nm.steps, growth_m=m, first_step=nm.first_step,
                                                          n_times=save.times, log_times=save.log_times)
    if first_step is not None:                  # 3D extrapolates through the scheme's order points
        first_step_floor_rule(first_step, scheme=scheme, predictor_extra=0)
    newton_rtol = nm.newton_rtol
    if newton_rtol is not None:
        newton_rtol = number("simulate3d: newton_rtol", newton_rtol, lo=0.0, lo_open=True, hi=1.0)
    kn, clamp_on = kernel, physics.clamp_on
    return SimpleNamespace(
        p0=p0 / nrm, x1=x1, per_run=p, twist_bc=twist_bc, solver=solver, precision=precision, scheme=scheme,
        steps=steps, first_step=first_step, growth_m=m, n_times=n_times, log_times=log_times,
        max_newton=integer("integrator.max_newton", nm.max_newton, lo=1, hi=1000), newton_rtol=newton_rtol,
        newton_keep=number("simulate3d: newton_keep", nm.newton_keep, lo=0.0, hi=1.0),
        newton_test=choice("integrator.newton_test",
                           default_newton_test(solver) if nm.newton_test is None else nm.newton_test, NEWTON_TESTS),
        clamp_on=None if clamp_on is None else flag("simulate3d: clamp_on", clamp_on),
        forces=flag("output.forces", save.forces), keep=choice("output.keep", save.keep, KEEP),
        reuse_jacobian=flag("simulate3d: reuse_jacobian", nm.reuse_jacobian),
        chunk_steps=integer("simulate3d: chunk_steps", kn.chunk_steps, lo=1),
        solve32=_solve32_3d(kn.solve32, solver, precision),
        mixed_switch=number("integrator.mixed_switch", nm.mixed_switch, lo=0.0, hi=1.0),
        block_dim=None if kn.block_dim is None else integer("simulate3d: block_dim", kn.block_dim, lo=1, hi=1024),
        run_fastest=None if kn.run_fastest is None else flag("simulate3d: run_fastest", kn.run_fastest),
        max_bytes=None if kn.max_bytes is None else number("simulate3d: max_bytes", kn.max_bytes, lo=1, hi=2**62,
                                                           integer=True))


def _solve32_3d(value, solver: str, precision: str):
    """Kernel.solve32 of a 3D batch: None (the engine's choice) or a flag; the chain solver on a
    float64 state only."""
    if value is None:
        return None
    value = flag("simulate3d: solve32", value)
    if value and (solver != "chain" or precision != "float64"):
        raise SceneError("simulate3d: solve32 (float32 factors under a float64 residual) needs "
                         "integrator.solver = 'chain' and integrator.precision = 'float64'")
    return value


# the fields of the option objects that the 3D engine does not read (they must keep their defaults)
_NOT3D_NUMERICS = ("predictor_extra", "mixed_newton_rtol")
_NOT3D_PHYSICS = ("protocol", "protocol_time", "ends") + tuple(p.name for p in effect_params())
_NOT3D_KERNEL = ("variant", "closed_jacobian")


def _same(value, default) -> bool:
    """value is the field's default (scalars and None compared by value, anything else by identity)."""
    if value is default:
        return True
    try:
        return bool(np.ndim(value) == 0 and np.ndim(default) == 0 and value == default)
    except Exception:
        return False
