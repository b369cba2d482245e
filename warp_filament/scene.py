"""Scene description: what to simulate.  A dataclass, a TOML loader and validation.

TOML layout (every key optional except drive.bu; unknown tables or keys are errors):

    [filament]   n_segments = 30, gamma = 0.5            # N links; gamma = eta_par / eta_perp
    [drive]      bu = 1.0, a = 0.0, t_final = 0.9 / bu   # buckling number, end asymmetry in [0, 1]
                 protocol = "constant", protocol_time = (none)   # end-speed profile: drive.py
                 ends = "driven"                                 # or "free": no end constraint, no drive
    [clamp]      c = 100.0                               # the table's presence turns the clamp on
    [flow]       shear = 0.0, extension = 0.0            # u = (extension x + shear y, -extension y)
    [thermal]    kt = 1e-3                               # Brownian forces, kT L / E_b (bdf1 only)
    [contact]    range = 0.5 / N, strength = 1.0         # steric repulsion (dense solver only)
    [initial]    noise_variance = 1e-14, seed = 0, file = "q0.npy"   # file: (runs, N+2) states
    [ensemble]   runs = 1
    [integrator] scheme = "bdf3", steps = (2000, 4000 if Bu < 2), first_step = (auto), growth_m = 64,
                 max_newton = 20, precision = "float64", solver = "chain"
    [output]     times = 11, log_times = 0, forces = true

Units: length L, time tau = eta_perp L^4 / E_b, force E_b / L^2 (model.md).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from .drive import PROTOCOLS, max_displacement
from .schemes import SCHEMES


class SceneError(ValueError):
    """A scene field is missing, unknown or out of range; the message names the field."""


@dataclass(frozen=True)
class Scene:
    bu: float
    n_segments: int = 30
    gamma: float = 0.5
    a: float = 0.0
    t_final: float | None = None
    clamp: float | None = None            # None: clamp off (not compiled); a number: C >= 0
    protocol: str = "constant"            # drive speed profile (drive.py); "constant" compiles no tables
    protocol_time: float | None = None    # fraction of t_final: ramp time, hold start or period
    ends: str = "driven"                  # "free": no end constraint and no drive (bu = 0)
    shear: float | None = None            # [flow] shear rate (1/tau): u_x += shear * y
    extension: float | None = None        # [flow] extension rate: u += extension * (x, -y)
    kt: float | None = None               # [thermal] temperature kT L / E_b; None: off (not compiled)
    contact_range: float | None = None    # [contact] range delta (L) of the steric repulsion, <= 1/N
    contact_strength: float | None = None  # [contact] strength eps (E_b / L): U = eps (delta / d - 1)^2
    noise_variance: float = 1e-14
    seed: int = 0
    initial_file: str | None = None
    runs: int = 1
    scheme: str = "bdf3"
    steps: int | None = None               # None: default_steps(bu, output_times)
    first_step: float | None = None       # None: 1e-3 of the fastest start time scale of the batch
    growth_m: int | None = None           # None: the scheme's default (64: ratio 1 + 1/64)
    max_newton: int = 20
    precision: str = "float64"
    solver: str = "chain"                 # "chain": O(N) elimination; "dense": LU with pivoting
    output_times: int = 11
    output_log_times: int = 0             # extra records spaced in log time over the start
    output_forces: bool = True

    def __post_init__(self):
        validate(self)

    @property
    def n_steps(self) -> int:
        """Uniform steps of the grid: ``steps``, or the default for this Bu."""
        return self.steps if self.steps is not None else default_steps(self.bu, self.output_times)

    @property
    def t_end(self) -> float:
        """Final time in units of tau (t_final, default 0.9 / Bu)."""
        return self.t_final if self.t_final is not None else 0.9 / self.bu

    @property
    def flow_gradient(self):
        """((gxx, gxy), (gyx, gyy)) of the background flow u = G x, or None when there is none."""
        if self.shear is None and self.extension is None:
            return None
        e, g = self.extension or 0.0, self.shear or 0.0
        return ((e, g), (0.0, -e))

    @property
    def contact(self):
        """(range, strength) of the steric repulsion (defaults 0.5 / N and 1), or None when off."""
        if self.contact_range is None and self.contact_strength is None:
            return None
        return (0.5 / self.n_segments if self.contact_range is None else self.contact_range,
                1.0 if self.contact_strength is None else self.contact_strength)

    def to_dict(self) -> dict:
        return asdict(self)


# TOML table.key -> Scene field
TOML_KEYS = {
    "filament": {"n_segments": "n_segments", "gamma": "gamma"},
    "drive": {"bu": "bu", "a": "a", "t_final": "t_final", "protocol": "protocol",
              "protocol_time": "protocol_time", "ends": "ends"},
    "flow": {"shear": "shear", "extension": "extension"},
    "thermal": {"kt": "kt"},
    "contact": {"range": "contact_range", "strength": "contact_strength"},
    "clamp": {"c": "clamp"},
    "initial": {"noise_variance": "noise_variance", "seed": "seed", "file": "initial_file"},
    "ensemble": {"runs": "runs"},
    "integrator": {"scheme": "scheme", "steps": "steps", "first_step": "first_step", "growth_m": "growth_m",
                   "max_newton": "max_newton", "precision": "precision",
                   "solver": "solver"},
    "output": {"times": "output_times", "log_times": "output_log_times", "forces": "output_forces"},
}
FIELD_TO_KEY = {f: f"{tab}.{k}" for tab, keys in TOML_KEYS.items() for k, f in keys.items()}


def _num(name, value, *, lo=None, hi=None, lo_open=False, integer=False):
    key = FIELD_TO_KEY.get(name, name)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise SceneError(f"{key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SceneError(f"{key} must be finite, got {value!r}")
    if integer and int(value) != value:
        raise SceneError(f"{key} must be an integer, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise SceneError(f"{key} must be {'>' if lo_open else '>='} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise SceneError(f"{key} must be <= {hi}, got {value!r}")


def default_steps(bu: float, output_times: int = 2) -> int:
    """Default uniform steps: 2000 for Bu >= 2 and 4000 below, where the flip (a snap-through on the
    elastic time scale, late in the run) needs the finer step: at Bu = 1, 3 of 48 runs fail to
    converge with 2000 steps and none with 4000.  Rounded up to a multiple of output_times - 1."""
    base = 2000 if bu >= 2.0 else 4000
    k = max(output_times - 1, 1)
    return -(-base // k) * k


def validate(s: Scene) -> None:
    """Raise SceneError naming the first bad field."""
    if not isinstance(s.scheme, str):
        raise SceneError(f"integrator.scheme must be a string naming a scheme ({sorted(SCHEMES)}), got {s.scheme!r}")
    if not isinstance(s.precision, str):
        raise SceneError(f"integrator.precision must be 'float64' or 'float32', got {s.precision!r}")
    _num("n_segments", s.n_segments, lo=3, integer=True)
    _num("gamma", s.gamma, lo=0.0, lo_open=True, hi=100.0)
    if s.ends not in ("driven", "free"):
        raise SceneError(f"drive.ends must be 'driven' or 'free', got {s.ends!r}")
    if s.ends == "free":
        _num("bu", s.bu)
        if s.bu != 0.0:
            raise SceneError(f"drive.ends = 'free' has no drive: drive.bu must be 0 or absent, got {s.bu!r}")
        if s.t_final is None:
            raise SceneError("drive.t_final is required with drive.ends = 'free' (there is no drive to set it)")
        if s.a != 0.0 or s.protocol != "constant" or s.clamp is not None:
            raise SceneError("drive.ends = 'free' takes no drive.a, drive.protocol or [clamp]")
    else:
        _num("bu", s.bu, lo=0.0, lo_open=True)
    for name in ("shear", "extension"):
        if getattr(s, name) is not None:
            _num(name, getattr(s, name))
    if s.kt is not None:
        _num("kt", s.kt, lo=0.0, lo_open=True)
        if s.scheme != "bdf1":
            raise SceneError("thermal.kt: [thermal] needs integrator.scheme = 'bdf1' (Brownian increments of "
                             "implicit Euler)")
    if s.contact is not None:
        if s.contact_range is not None:
            _num("contact_range", s.contact_range, lo=0.0, lo_open=True, hi=1.0 / s.n_segments)
        if s.contact_strength is not None:
            _num("contact_strength", s.contact_strength, lo=0.0, lo_open=True)
        if s.solver != "dense":
            key = "contact.range" if s.contact_range is not None else "contact.strength"
            raise SceneError(f"{key}: [contact] needs integrator.solver = 'dense' (the steric forces couple "
                             "distant links, which the chain elimination cannot take)")
    if s.solver != "chain":
        for on, key in ((s.ends == "free", "drive.ends = 'free'"), (s.shear is not None, "flow.shear"),
                        (s.extension is not None, "flow.extension"), (s.kt is not None, "thermal.kt")):
            if on:
                raise SceneError(f"{key} needs integrator.solver = 'chain'")
    _num("a", s.a, lo=0.0, hi=1.0)
    if not isinstance(s.protocol, str) or s.protocol not in PROTOCOLS:
        raise SceneError(f"drive.protocol must be one of {PROTOCOLS}, got {s.protocol!r}")
    if s.protocol == "constant":
        if s.protocol_time is not None:
            raise SceneError("drive.protocol_time is only used by the ramp, hold and oscillate protocols")
    else:
        if s.protocol_time is None:
            raise SceneError(f"drive.protocol_time is required by drive.protocol = {s.protocol!r} "
                             "(a fraction of t_final in (0, 1])")
        _num("protocol_time", s.protocol_time, lo=0.0, lo_open=True, hi=1.0)
    if s.t_final is not None:
        _num("t_final", s.t_final, lo=0.0, lo_open=True)
        reach = s.bu * s.t_final * max_displacement(s.protocol, s.protocol_time)
        if reach >= 1.0:
            raise SceneError(f"drive.t_final: Bu * t_final * max D = {reach:g} must be < 1 (got t_final = "
                             f"{s.t_final:g}): at that point the ends are one length apart on the other side "
                             "and the filament cannot follow")
    if s.clamp is not None:
        _num("clamp", s.clamp, lo=0.0)
    _num("noise_variance", s.noise_variance, lo=0.0)
    _num("seed", s.seed, lo=0, integer=True)
    _num("runs", s.runs, lo=1, integer=True)
    if s.scheme not in SCHEMES:
        raise SceneError(f"integrator.scheme: unknown scheme {s.scheme!r}; choose one of {sorted(SCHEMES)}")
    _num("output_times", s.output_times, lo=2, integer=True)
    if s.steps is not None:
        _num("steps", s.steps, lo=1, integer=True)
    steps = s.n_steps
    m = SCHEMES[s.scheme].growth_m if s.growth_m is None else s.growth_m
    _num("growth_m", m, lo=1, hi=4096, integer=True)
    if steps < m + 2:
        raise SceneError(f"integrator.steps must be >= growth_m + 2 = {m + 2}, got {steps}")
    if s.first_step is not None:
        _num("first_step", s.first_step, lo=0.0, lo_open=True)
        if s.first_step >= 1.0 / steps:
            raise SceneError(f"integrator.first_step must be < 1/steps = {1.0 / steps:g}, got {s.first_step}")
    _num("max_newton", s.max_newton, lo=1, hi=1000, integer=True)
    if s.solver not in ("chain", "dense"):
        raise SceneError(f"integrator.solver must be 'chain' or 'dense', got {s.solver!r}")
    if s.precision not in ("float64", "float32"):
        raise SceneError(f"integrator.precision must be 'float64' or 'float32', got {s.precision!r}")
    if steps % (s.output_times - 1):
        raise SceneError(f"integrator.steps ({steps}) must be a multiple of output.times - 1 "
                         f"({s.output_times - 1}) so that record times are grid points")
    _num("output_log_times", s.output_log_times, lo=0, hi=100000, integer=True)
    if not isinstance(s.output_forces, bool):
        raise SceneError(f"output.forces must be true or false, got {s.output_forces!r}")
    if s.initial_file is not None and (not isinstance(s.initial_file, str) or not s.initial_file):
        raise SceneError(f"initial.file must be a path (a non-empty string), got {s.initial_file!r}")
    if s.initial_file is None and s.noise_variance == 0.0 and s.ends != "free":
        raise SceneError("initial.noise_variance = 0 gives an exactly straight filament, where the system is "
                         "singular (the two x-constraints coincide); use a positive variance or initial.file")


def scene_from_dict(d: dict) -> Scene:
    """Build a Scene from the nested TOML dict, rejecting unknown tables and keys."""
    kw = {}
    for table, content in d.items():
        if table not in TOML_KEYS:
            raise SceneError(f"unknown table [{table}]; allowed: {', '.join(TOML_KEYS)}")
        if not isinstance(content, dict):
            raise SceneError(f"[{table}] must be a table")
        for key, value in content.items():
            if key not in TOML_KEYS[table]:
                raise SceneError(f"unknown key {table}.{key}; allowed in [{table}]: {', '.join(TOML_KEYS[table])}")
            kw[TOML_KEYS[table][key]] = value
    if "clamp" in d and "clamp" not in kw:
        raise SceneError("clamp.c is required when the [clamp] table is present")
    if "contact" in d and "contact_strength" not in kw:
        kw["contact_strength"] = 1.0           # the table's presence turns the contact on
    if "bu" not in kw:
        if kw.get("ends") == "free":
            kw["bu"] = 0.0
        else:
            raise SceneError("drive.bu is required")
    return Scene(**kw)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file; a relative initial.file is taken from the file's folder."""
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    scene = scene_from_dict(d)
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


def initial_states(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(theta0 (runs, N) segment angles, x1 (runs, 2)) at t = 0.

    Noise: run i draws (theta_1, alpha_2..alpha_N) ~ Normal(0, noise_variance) from its own stream
    numpy.random.default_rng([seed, i]), so a run's start does not depend on the batch it is in.
    File: a .npy array (runs, N+2) of q = (x_1, y_1, theta_1, alpha_2..alpha_N)."""
    n = scene.n_segments
    if scene.initial_file is not None:
        try:
            q0 = np.load(scene.initial_file)
        except (OSError, ValueError) as e:
            raise SceneError(f"initial.file: cannot read {scene.initial_file!r}: {e}") from None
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
