"""Scene description: what to simulate.  A dataclass, a TOML loader and validation.

TOML layout (every key optional except drive.bu; unknown tables or keys are errors):

    [filament]   n_segments = 30, gamma = 0.5            # N links; gamma = eta_par / eta_perp
                 dimension = 2                           # 3: the 3D filament of docs/model3d.md, with
                 twist_ratio = 1.0, spin_drag = 5e-4,    #   twist stiffness / bending, rotational drag
                 twist_bc = "free", end_moment = 0.0     #   about the tangent, "free"/"held", Greenhill couple
    [drive]      bu = 1.0, a = 0.0, t_final = 0.9 / bu   # buckling number, end asymmetry in [0, 1]
                 protocol = "constant", protocol_time = (none)   # end-speed profile: drive.py
                 ends = "driven"                                 # or "free": no end constraint, no drive
    [clamp]      c = 100.0                               # the table's presence turns the clamp on
    [flow]       shear = 0.0, extension = 0.0            # u = (extension x + shear y, -extension y)
    [thermal]    kt = 1e-3                               # Brownian forces, kT L / E_b (bdf1 only)
    [contact]    range = 0.5 / N, strength = 1.0         # steric repulsion (dense solver only)
    [body_force] fx = 0.0, fy = 0.0                      # uniform force per unit length, E_b / L^3
    [initial]    noise_variance = 1e-14, seed = 0, file = "q0.npy"   # file: (runs, N+2) states
                 noise_variance_z = (noise_variance)     # 3D: out-of-plane joint noise (0: planar start)
    [ensemble]   runs = 1
    [integrator] scheme = "bdf3", uniform_steps = (2000, 4000 if Bu < 2), first_step = (auto), growth_m = 64,
                 max_newton = 20, precision = "float64", solver = "chain",
                 newton_test = (carried; update for dense)  # or "update" / "rate": Newton acceptance tests
                 predictor_extra = (engine default)       # Newton predictor through order + this many points
    [output]     times = 11, log_times = 0, forces = true, keep = "all" (or "final")

Units: length L, time tau = eta_perp L^4 / E_b, force E_b / L^2 (model.md).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import asdict, field, fields, make_dataclass
from pathlib import Path

import numpy as np

from .drive import PROTOCOLS
from .effects import EFFECTS
from .effects import scene_fields as effect_fields
from .schemes import SCHEMES, max_predictor_extra


from .validate import (ENDS, KEEP, MAX_INDEX, MAX_SEGMENTS, MAX_STEPS, NEWTON_TESTS, PRECISIONS, SOLVERS, SceneError, check_memory,
                       choice, effect_rules, flag, grid_rules, number, reach_rule, read_toml, record_count)


# The Scene's fields, in order: the base model's, then the effects' own (``effects.SceneField``, registry
# order), then the rest of the base model's.  (name, annotation[, default])
_HEAD = (
    ("bu", "float"),
    ("n_segments", "int", 30),
    ("gamma", "float", 0.5),
    ("a", "float", 0.0),
    ("t_final", "float | None", None),
    ("clamp", "float | None", None),            # None: clamp off (not compiled); a number: C >= 0
    ("protocol", "str", "constant"),            # drive speed profile (drive.py); "constant" compiles no tables
    ("protocol_time", "float | None", None),    # fraction of t_final: ramp time, hold start or period
    ("ends", "str", "driven"),                  # "free": no end constraint and no drive (bu = 0)
)
# here the effects' fields: [flow] shear, extension (1/tau); [thermal] kt (kT L / E_b; None: off);
# [contact] contact_range (L, <= 1/N), contact_strength (E_b / L); [body_force] body_fx, body_fy (E_b / L^3)
_TAIL = (
    ("noise_variance", "float", 1e-14),
    ("seed", "int", 0),
    ("initial_file", "str | None", None),
    ("runs", "int", 1),
    ("scheme", "str", "bdf3"),
    ("steps", "int | None", None),              # None: default_steps(bu, output_times)
    ("first_step", "float | None", None),       # None: 1e-3 of the fastest start time scale of the batch
    ("growth_m", "int | None", None),           # None: the scheme's default (64: ratio 1 + 1/64)
    ("max_newton", "int", 20),
    ("precision", "str", "float64"),
    ("solver", "str", "chain"),                 # "chain": O(N) elimination; "dense": LU with pivoting
    ("newton_test", "str | None", None),        # Newton acceptance (None: validate.default_newton_test)
    ("predictor_extra", "int | None", None),    # None: schemes.PREDICTOR_EXTRA (engine.simulate)
    ("output_times", "int", 11),
    ("output_log_times", "int", 0),             # extra records spaced in log time over the start
    ("output_forces", "bool", True),
    ("output_keep", "str", "all"),              # "all" records, or "final": the last record (classes from all)
    ("dimension", "int", 2),                    # 3: docs/model3d.md (engine3d); a 2D scene compiles nothing of 3D
    ("twist_ratio", "float | None", None),      # 3D: twist / bending stiffness (default 1)
    ("spin_drag", "float | None", None),        # 3D: rotational drag about the tangent, eta_perp L^2 (default 5e-4)
    ("twist_bc", "str | None", None),           # 3D: "free" (default) or "held" at both ends
    ("end_moment", "float | None", None),       # 3D: dead axial end couples +-M e_x (E_b / L), free twist only
    ("noise_variance_z", "float | None", None),  # 3D: out-of-plane joint-angle variance (default noise_variance)
)


class _SceneBase:
    """What to simulate; validated when built (``validate``: SceneError naming the first bad field),
    integers given as whole floats converted to int."""

    def __post_init__(self):
        for name, value in validate(self).items():      # whole floats -> int, numpy scalars -> Python
            object.__setattr__(self, name, value)

    @property
    def n_steps(self) -> int:
        """Uniform steps of the grid: ``steps``, or the default for this Bu."""
        return self.steps if self.steps is not None else default_steps(self.bu, self.output_times)

    @property
    def t_end(self) -> float:
        """Final time in units of tau (t_final, default 0.9 / Bu)."""
        return self.t_final if self.t_final is not None else 0.9 / self.bu

    def to_dict(self) -> dict:
        return asdict(self)


def _field(spec):
    return (spec[0], spec[1]) if len(spec) == 2 else (spec[0], spec[1], field(default=spec[2]))


def _make_scene():
    """The Scene dataclass (frozen): the base fields and the effects' (``effects.SceneField``), with
    the effects' properties (``Effect.props``: flow_gradient, contact, body_force, ...)."""
    specs = [_field(f) for f in _HEAD] + [(f.name, f.type, field(default=f.default)) for f in effect_fields()] \
        + [_field(f) for f in _TAIL]
    props = {name: property(fn, doc=fn.__doc__) for e in EFFECTS for name, fn in e.props.items()}
    cls = make_dataclass("Scene", specs, bases=(_SceneBase,), namespace=props, frozen=True)
    cls.__module__ = __name__
    cls.__doc__ = _SceneBase.__doc__
    return cls


Scene = _make_scene()


# TOML table.key -> Scene field: the base model's, then the keys and tables of the effects (registry)
TOML_KEYS = {
    "filament": {"n_segments": "n_segments", "gamma": "gamma", "dimension": "dimension",
                 "twist_ratio": "twist_ratio", "spin_drag": "spin_drag", "twist_bc": "twist_bc",
                 "end_moment": "end_moment"},
    "drive": {"bu": "bu", "a": "a", "t_final": "t_final"},
    "initial": {"noise_variance": "noise_variance", "seed": "seed", "file": "initial_file",
                "noise_variance_z": "noise_variance_z"},
    "ensemble": {"runs": "runs"},
    "integrator": {"scheme": "scheme", "uniform_steps": "steps", "first_step": "first_step", "growth_m": "growth_m",
                   "max_newton": "max_newton", "precision": "precision",
                   "solver": "solver", "newton_test": "newton_test", "predictor_extra": "predictor_extra"},
    "output": {"times": "output_times", "log_times": "output_log_times", "keep": "output_keep"},
}
for _e in EFFECTS:
    for _table, _keys in _e.toml.items():
        TOML_KEYS.setdefault(_table, {}).update(_keys)
FIELD_TO_KEY = {f: f"{tab}.{k}" for tab, keys in TOML_KEYS.items() for k, f in keys.items()}


def _num(name, value, *, lo=None, hi=None, lo_open=False, integer=False):
    """validate.number with the field's TOML key; returns the converted value."""
    return number(FIELD_TO_KEY.get(name, name), value, lo=lo, hi=hi, lo_open=lo_open, integer=integer)


def default_steps(bu: float, output_times: int = 2) -> int:
    """Default uniform steps: 2000 for Bu >= 2 and 4000 below, where the flip (a snap-through on the
    elastic time scale, late in the run) needs the finer step: at Bu = 1, 3 of 48 runs fail to
    converge with 2000 steps and none with 4000.  Rounded up to a multiple of output_times - 1."""
    base = 2000 if bu >= 2.0 else 4000
    k = max(output_times - 1, 1)
    return -(-base // k) * k


def validate(s: Scene) -> dict:
    """Raise SceneError naming the first bad field; return the fields whose value was converted
    (integers given as whole floats or numpy scalars -> int, numpy floats -> float).

    Checks: every number finite and in range (N in [3, 100000], gamma in (0, 100], Bu > 0 (0 with free
    ends), a in [0, 1], C >= 0, t_final > 0 with Bu t_final max D < 1, kt > 0, contact range in
    (0, 1/N], strength > 0, noise_variance >= 0, seed >= 0, runs in [1, 2**31), steps in
    [growth_m + 2, 1e8] and a multiple of output.times - 1, growth_m in [1, 4096], first_step in
    (0, 1/steps), max_newton in [1, 1000], log_times in [0, 100000]); integers are integers (whole
    floats accepted); names among the known schemes, solvers, precisions, protocols and ends;
    output.forces a bool; initial.file a non-empty string; and the effect rules shared with the
    engine (``validate.effect_rules``)."""
    out = {}

    def put(name, value):
        if value is not getattr(s, name):
            out[name] = value
        return value

    choice("integrator.scheme", s.scheme, tuple(sorted(SCHEMES)))
    choice("integrator.precision", s.precision, PRECISIONS)
    if s.newton_test is not None:
        choice("integrator.newton_test", s.newton_test, NEWTON_TESTS)
    if s.predictor_extra is not None:
        put("predictor_extra", _num("predictor_extra", s.predictor_extra, lo=0,
                                    hi=max_predictor_extra(s.scheme), integer=True))
    n = put("n_segments", _num("n_segments", s.n_segments, lo=3, hi=MAX_SEGMENTS, integer=True))
    put("gamma", _num("gamma", s.gamma, lo=0.0, lo_open=True, hi=100.0))
    choice("drive.ends", s.ends, ENDS)
    if s.ends == "free":
        bu = put("bu", _num("bu", s.bu))
        if bu != 0.0:
            raise SceneError(f"drive.ends = 'free' has no drive: drive.bu must be 0 or absent, got {s.bu!r}")
        if s.t_final is None:
            raise SceneError("drive.t_final is required with drive.ends = 'free' (there is no drive to set it)")
        if s.a != 0.0 or s.protocol != "constant" or s.clamp is not None:
            raise SceneError("drive.ends = 'free' takes no drive.a, drive.protocol or [clamp]")
    else:
        bu = put("bu", _num("bu", s.bu, lo=0.0, lo_open=True))
    for f in effect_fields():            # the effects' fields (registry: effects.SceneField)
        if getattr(s, f.name) is not None:
            put(f.name, _num(f.name, getattr(s, f.name), **f.check_bounds(n)))
    choice("integrator.solver", s.solver, SOLVERS)
    out.update(_validate_3d(s))          # before the 2D effect rules: a 3D scene is told what 3D lacks
    effect_rules(scheme=s.scheme, solver=s.solver, on={e.switch: e.scene_on(s) for e in EFFECTS}, scene=s)
    put("a", _num("a", s.a, lo=0.0, hi=1.0))
    choice("drive.protocol", s.protocol, PROTOCOLS)
    if s.protocol == "constant":
        if s.protocol_time is not None:
            raise SceneError("drive.protocol_time is only used by the ramp, hold and oscillate protocols")
    else:
        if s.protocol_time is None:
            raise SceneError(f"drive.protocol_time is required by drive.protocol = {s.protocol!r} "
                             "(a fraction of t_final in (0, 1])")
        put("protocol_time", _num("protocol_time", s.protocol_time, lo=0.0, lo_open=True, hi=1.0))
    if s.t_final is not None:
        tf = put("t_final", _num("t_final", s.t_final, lo=0.0, lo_open=True))
        reach_rule(bu, tf, s.protocol, s.protocol_time)
    if s.clamp is not None:
        put("clamp", _num("clamp", s.clamp, lo=0.0))
    put("noise_variance", _num("noise_variance", s.noise_variance, lo=0.0))
    put("seed", _num("seed", s.seed, lo=0, hi=2**63 - 1, integer=True))
    put("runs", _num("runs", s.runs, lo=1, hi=MAX_INDEX, integer=True))
    times = put("output_times", _num("output_times", s.output_times, lo=2, hi=MAX_INDEX, integer=True))
    if s.steps is not None:
        steps = put("steps", _num("steps", s.steps, lo=1, hi=MAX_STEPS, integer=True))
    else:
        steps = default_steps(bu, times)
    if s.growth_m is not None:
        put("growth_m", _num("growth_m", s.growth_m, lo=1, hi=4096, integer=True))
    m = SCHEMES[s.scheme].growth_m if s.growth_m is None else out.get("growth_m", s.growth_m)
    log_times = put("output_log_times", _num("output_log_times", s.output_log_times, lo=0, hi=100000,
                                             integer=True))
    first = None if s.first_step is None else put("first_step", _num("first_step", s.first_step, lo=0.0,
                                                                      lo_open=True))
    grid_rules(steps=steps, growth_m=m, first_step=first, n_times=times, log_times=log_times)
    put("max_newton", _num("max_newton", s.max_newton, lo=1, hi=1000, integer=True))
    flag("output.forces", s.output_forces)
    choice("output.keep", s.output_keep, KEEP)
    if s.initial_file is not None and (not isinstance(s.initial_file, str) or not s.initial_file):
        raise SceneError(f"initial.file must be a path (a non-empty string), got {s.initial_file!r}")
    if s.initial_file is None and s.noise_variance == 0.0 and s.ends != "free":
        raise SceneError("initial.noise_variance = 0 gives an exactly straight filament, where the system is "
                         "singular (the two x-constraints coincide); use a positive variance or initial.file")
    _table_rule(s, first, steps, bu)
    return out


def _table_rule(s: Scene, first, steps: int, bu: float) -> None:
    """The grid's first step (given, or for a 2D noise start the one ``api.first_step`` derives from
    initial.noise_variance: 1e-5 of var (N+1) / (8 Bu t_final), at most 0.1/steps) must keep the
    scheme tables finite (``validate.first_step_floor_rule``)."""
    from .validate import first_step_floor_rule

    kw = dict(scheme=s.scheme, predictor_extra=s.predictor_extra)
    if first is not None:
        first_step_floor_rule(first, **kw)
    elif s.initial_file is None and s.ends != "free" and s.dimension == 2 and s.noise_variance > 0:
        t_end = s.t_final if s.t_final is not None else 0.9 / bu
        onset = s.noise_variance * (s.n_segments + 1) / (8.0 * bu * t_end)
        derived = min(1e-5 * onset, 0.1 / steps)
        first_step_floor_rule(derived, key="initial.noise_variance", **kw,
                              why=f" = {s.noise_variance:g} (no integrator.first_step given)")


THREE_D_FIELDS = ("twist_ratio", "spin_drag", "twist_bc", "end_moment", "noise_variance_z")


def _validate_3d(s: Scene) -> dict:
    """The 3D keys: filament.dimension in {2, 3}; the 3D-only keys only with dimension = 3; twist_ratio,
    spin_drag > 0, twist_bc "free"/"held", end_moment finite (free twist only), noise_variance_z >= 0;
    what the 3D engine does not have (other solvers, protocols, free ends, flow, thermal noise, contact,
    initial.file, mixed precision, the rate test, float32 linear algebra, on-chip layouts) refused with
    the key named."""
    out = {}
    dim = _num("dimension", s.dimension, integer=True)
    if dim not in (2, 3):
        raise SceneError(f"filament.dimension must be 2 or 3, got {s.dimension!r}")
    if dim != s.dimension or type(dim) is not type(s.dimension):
        out["dimension"] = dim
    if dim == 2:
        for name in THREE_D_FIELDS:
            if getattr(s, name) is not None:
                raise SceneError(f"{FIELD_TO_KEY[name]} is a 3D key: it needs filament.dimension = 3")
        return out
    for name in ("twist_ratio", "spin_drag"):
        if getattr(s, name) is not None:
            out[name] = _num(name, getattr(s, name), lo=0.0, lo_open=True)
    if s.end_moment is not None:
        out["end_moment"] = _num("end_moment", s.end_moment)
    if s.noise_variance_z is not None:
        out["noise_variance_z"] = _num("noise_variance_z", s.noise_variance_z, lo=0.0)
    if s.twist_bc is not None:
        choice("filament.twist_bc", s.twist_bc, ("free", "held"))
        if s.twist_bc == "held" and s.end_moment not in (None, 0.0):
            raise SceneError("filament.end_moment needs filament.twist_bc = 'free' (a held end takes the moment)")
    rules = [("integrator.solver", s.solver != "chain", "the 3D engine has its own (dense) solver"),
             ("drive.protocol", s.protocol != "constant", "3D drives at constant speed"),
             ("drive.ends", s.ends != "driven", "3D ends are driven"),
             *((f"[{e.table}]", e.scene_on(s), e.three_d) for e in EFFECTS if e.three_d),
             ("initial.file", s.initial_file is not None, "3D starts from noise"),
             ("integrator.precision", s.precision == "mixed", "3D runs in float64 or float32"),
             ("integrator.predictor_extra", s.predictor_extra is not None, "3D extrapolates through order points")]
    for key, bad, why in rules:
        if bad:
            raise SceneError(f"{key} is not available with filament.dimension = 3 ({why})")
    return out


# keys of older scene files that no longer mean anything: read with a warning, not an error
RETIRED_KEYS = {"integrator.onchip_layout": "the engine picks the kernel layout (warp_filament/variants.py)",
                "integrator.solve_precision": "the on-chip kernel's float32 linear algebra is the engine's choice "
                                              "(warp_filament/variants.py)"}


class RetiredKeyWarning(UserWarning):
    """A scene file names a key that older versions read and this one ignores (or reads under its new name)."""


# keys of older scene files read under their new name, with a warning
RENAMED_KEYS = {"integrator.steps": ("integrator.uniform_steps", "the uniform steps after the geometric start, "
                                     "which adds its own steps (the run prints the total)")}


def scene_from_dict(d: dict) -> Scene:
    """Build a Scene from the nested TOML dict, rejecting unknown tables and keys, a table that is
    not a table and a missing drive.bu; the values are checked by ``validate``."""
    kw = {}
    for table, content in d.items():
        if table not in TOML_KEYS:
            raise SceneError(f"unknown table [{table}]; allowed: {', '.join(TOML_KEYS)}")
        if not isinstance(content, dict):
            raise SceneError(f"[{table}] must be a table")
        for key, value in list(content.items()):
            if f"{table}.{key}" in RENAMED_KEYS:
                new, what = RENAMED_KEYS[f"{table}.{key}"]
                if new.split(".")[1] in content:
                    raise SceneError(f"{table}.{key} and {new} name the same setting: keep {new}")
                warnings.warn(f"{table}.{key} is read as {new}: {what}", RetiredKeyWarning, stacklevel=2)
                key = new.split(".")[1]
            if f"{table}.{key}" in RETIRED_KEYS:
                warnings.warn(f"{table}.{key} is ignored: {RETIRED_KEYS[f'{table}.{key}']}", RetiredKeyWarning,
                              stacklevel=2)
                continue
            if key not in TOML_KEYS[table]:
                raise SceneError(f"unknown key {table}.{key}; allowed in [{table}]: {', '.join(TOML_KEYS[table])}")
            kw[TOML_KEYS[table][key]] = value
    if "clamp" in d and "clamp" not in kw:
        raise SceneError("clamp.c is required when the [clamp] table is present")
    for e in EFFECTS:                          # the table's presence turns the effect on (e.g. [contact])
        if e.on_table and e.table in d:
            for name, value in e.on_table.items():
                kw.setdefault(name, value)
    if "bu" not in kw:
        if kw.get("ends") == "free":
            kw["bu"] = 0.0
        else:
            raise SceneError("drive.bu is required")
    return Scene(**kw)


def load_scene(path: str | Path, overrides=()) -> Scene:
    """Read and validate a scene TOML file (``validate.read_toml``: a missing path, a folder, non-UTF-8
    bytes or invalid TOML is a SceneError naming the path); a relative initial.file is taken from
    the file's folder.  overrides: ``key=value`` items set before validation (``overrides.apply``)."""
    from .overrides import apply

    path = Path(path)
    scene = scene_from_dict(apply(read_toml(path, "scene"), overrides))
    if scene.initial_file is not None and not Path(scene.initial_file).is_absolute():
        kw = scene.to_dict()
        kw["initial_file"] = str(path.parent / scene.initial_file)
        scene = Scene(**kw)
    return scene


def scene_fields() -> list[str]:
    return [f.name for f in fields(Scene)]


def noise(scene: Scene, runs: np.ndarray) -> np.ndarray:
    """(theta_1, alpha_2..alpha_N) of the given run indices, shape (len(runs), N): run i draws
    Normal(0, noise_variance) from its own stream numpy.random.default_rng([seed, i])."""
    sd = math.sqrt(scene.noise_variance)
    return np.stack([np.random.default_rng([scene.seed, int(i)]).normal(0.0, sd, scene.n_segments) for i in runs])


def initial_states3d(scene: Scene, runs=None) -> tuple[np.ndarray, np.ndarray]:
    """(p0 (runs, N, 4) link quaternions, x1 (runs, 3)) of a 3D scene at t = 0, for the run indices
    ``runs`` (default 0..scene.runs-1).  The in-plane joint angles are exactly the 2D scene's
    (``noise``: same streams), the out-of-plane ones Normal(0, noise_variance_z) from the stream
    numpy.random.default_rng([seed, i, 3]) of run i (none drawn when the variance is 0: a planar
    start, the 2D engine's)."""
    from .engine3d import start_quaternions

    runs = np.arange(scene.runs) if runs is None else np.asarray(runs)
    alpha = noise(scene, runs)
    vz = scene.noise_variance if scene.noise_variance_z is None else scene.noise_variance_z
    if vz > 0:
        beta = np.stack([np.random.default_rng([scene.seed, int(i), 3]).normal(0.0, math.sqrt(vz), scene.n_segments)
                         for i in runs])
    else:
        beta = np.zeros_like(alpha)
    return start_quaternions(alpha, beta), np.zeros((len(runs), 3))


def initial_states(scene: Scene, *, checked: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(theta0 (runs, N) segment angles, x1 (runs, 2)) at t = 0.

    Noise: run i draws (theta_1, alpha_2..alpha_N) ~ Normal(0, noise_variance) from its own stream
    numpy.random.default_rng([seed, i]), so a run's start does not depend on the batch it is in.
    File: a .npy array (runs, N+2) of q = (x_1, y_1, theta_1, alpha_2..alpha_N); a folder, an
    unreadable or empty file, a pickle, a non-real dtype, the wrong shape or NaN/Inf is a SceneError
    naming initial.file.  An exactly straight start (singular) is refused too.  The host memory of
    the batch is checked first unless ``checked`` (``validate.preflight_run`` did)."""
    n = scene.n_segments
    if not checked:                  # checked: validate.preflight_run has done it
        check_memory(scene.runs, n, record_count(scene.output_times, scene.output_log_times), 0,
                     dimension=scene.dimension)
    if scene.initial_file is not None:
        if Path(scene.initial_file).is_dir():
            raise SceneError(f"initial.file: {scene.initial_file!r} is a directory, not a .npy file")
        try:
            q0 = np.load(scene.initial_file, allow_pickle=False)
        except Exception as e:             # missing, empty (EOFError), not .npy, a pickle, ...
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise SceneError(f"initial.file: cannot read {scene.initial_file!r} as a .npy array: {msg}") from None
        if not isinstance(q0, np.ndarray) or q0.dtype.kind not in "iuf":
            raise SceneError(f"initial.file: {scene.initial_file!r} must hold a real array, got "
                             f"{getattr(q0, 'dtype', type(q0))}")
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.ndim == 1:
            q0 = q0[None, :]
        if q0.shape != (scene.runs, n + 2):
            raise SceneError(f"initial.file: expected shape (runs, N+2) = ({scene.runs}, {n + 2}), "
                             f"got {q0.shape}")
        if not np.all(np.isfinite(q0)):
            raise SceneError("initial.file: contains NaN or Inf")
    else:
        q0 = np.zeros((scene.runs, n + 2))
        q0[:, 2:] = noise(scene, np.arange(scene.runs))
    theta0 = np.cumsum(q0[:, 2:], axis=1)
    straight = np.all(theta0 == theta0[:, :1], axis=1)
    if np.any(straight) and scene.ends != "free":
        raise SceneError(f"initial state of run(s) {np.flatnonzero(straight)[:5].tolist()} is exactly straight: "
                         "the system is singular there; perturb it")
    return theta0, q0[:, :2].copy()
