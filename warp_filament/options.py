"""The typed options of ``engine.simulate`` and ``engine3d.simulate3d`` (plus ``Rod``): what each run is, how to integrate, which effects, what to
record and how to launch.

    simulate(theta0, x1, RunParams(bu=10.0, t_final=0.09),
             numerics=Numerics(steps=2000), physics=Physics(clamp_on=True), save=SaveAt(times=51))

Each field has one home here; ``split`` sorts flat keywords (as a scene or a script holds them) into
the objects, so that a keyword's owner is decided in one place.  Every field is checked by
``validate.simulate_args`` when ``simulate`` is called (SceneError naming the field).
Units: length L, time tau = eta_perp L^4 / E_b, force E_b / L^2 (docs/model.md).
"""
from __future__ import annotations

import textwrap
from dataclasses import dataclass, field, fields, make_dataclass

from .effects import params as effect_params


@dataclass(frozen=True)
class RunParams:
    """Per-run physical parameters, each a scalar or a (runs,) array: Bu, the end asymmetry a in
    [0, 1], the clamp C >= 0, gamma = eta_par / eta_perp, t_final (tau; default 0.9 / Bu);
    seeds (runs,) integers of the Brownian streams (None: the run index)."""
    bu: object
    a: object = 0.0
    clamp: object = 0.0
    gamma: object = 0.5
    t_final: object = None
    seeds: object = None


@dataclass(frozen=True)
class Numerics:
    """How to integrate: BDF ``scheme`` (bdf1-3), ``steps`` uniform steps in tau / t_final after a
    geometric start of ratio 1 + 1/growth_m from ``first_step`` (None: 1e-5 of the onset time);
    ``precision`` float64 | float32 | mixed (float64 to tau = mixed_switch, then float32);
    ``solver`` chain (O(N)) | dense (LU, the reference); Newton: at most ``max_newton`` iterations
    to ``newton_rtol`` (None: 1e-10 in float64, 1e-5 in float32), acceptance ``newton_test``
    (update | rate | carried; None: carried, update with the dense solver), predictor through order
    + ``predictor_extra`` points (None: the engine's), simplified Newton (``reuse_jacobian``) kept
    while corrections shrink by ``newton_keep``."""
    scheme: str = "bdf3"
    steps: int = 2000
    first_step: float | None = None
    growth_m: int | None = None
    precision: str = "float64"
    solver: str = "chain"
    max_newton: int = 20
    newton_rtol: float | None = None
    newton_test: str | None = None
    predictor_extra: int | None = None
    reuse_jacobian: bool = True
    newton_keep: float = 0.05
    mixed_switch: float = 0.02
    mixed_newton_rtol: float | None = None


def _make_physics():
    """The Physics dataclass (frozen): the drive's and the clamp's fields, then each effect's own
    (``effects.Param``, registry order)."""
    params = effect_params()
    specs = [("clamp_on", "bool | None", field(default=None)), ("protocol", "str", field(default="constant")),
             ("protocol_time", "float | None", field(default=None)), ("ends", "str", field(default="driven"))] \
        + [(p.name, p.type, field(default=p.default)) for p in params]
    cls = make_dataclass("Physics", specs, frozen=True)
    cls.__module__ = __name__
    text = ("Which effects a batch compiles in, and their parameters (one value for the batch): ``clamp_on`` "
            "(None: on where any C != 0), the drive ``protocol`` and ``protocol_time`` (fraction of t_final; "
            "drive.py), ``ends`` driven | free" + "".join(f", {p.doc}" for p in params) + ".")
    cls.__doc__ = textwrap.fill(text, 100, subsequent_indent="    ", break_on_hyphens=False)
    return cls


Physics = _make_physics()


@dataclass(frozen=True)
class SaveAt:
    """What is recorded: ``times`` records uniformly spaced in tau (0 and t_final included),
    ``log_times`` extra ones spaced in log time over the singular start, ``forces`` the end forces;
    ``keep`` which records come back to the host: "all", or "final" (the last one; less copying,
    the same numbers)."""
    times: int = 11
    log_times: int = 0
    forces: bool = True
    keep: str = "all"


@dataclass(frozen=True)
class Kernel:
    """How a batch is launched (results do not depend on it beyond round-off and the Newton
    tolerance): ``variant`` auto | onchip | global | unfused (auto: the table of ``variants``),
    ``solve32`` the on-chip kernel's Newton linear algebra in float32 under a float64 residual
    (None: the table's), ``block_dim`` CUDA threads per block (None: the kernel's), ``chunk_steps``
    steps per launch, ``max_bytes`` device memory a batch may use (None: 80 % of the free memory;
    larger batches run as sub-batches), ``closed_jacobian`` (dense: the drag Jacobian in closed form),
    ``run_fastest`` (3D only, ``engine3d.simulate3d``): memory order of the per-run scratch, run index
    fastest (None: on CUDA, coalesced across threads) or slowest (the CPU's); the numbers do not
    depend on it."""
    variant: str = "auto"
    solve32: bool | None = None
    block_dim: int | None = None
    chunk_steps: int = 250
    max_bytes: int | None = None
    closed_jacobian: bool = True
    run_fastest: bool | None = None


DEFAULT_SPIN_DRAG = 5e-4      # zeta / eta_perp L^2 at aspect ratio 1/100 (slender-body; docs/model3d.md)


@dataclass(frozen=True)
class Rod:
    """The 3D rod's own options (``engine3d.simulate3d``): ``twist_ratio`` (twist / bend stiffness),
    ``spin_drag`` (zeta / eta_perp L^2) and ``end_moment`` (M, free twist only), each a scalar or a
    (runs,) array, and ``twist_bc`` free | held (the batch's)."""
    twist_ratio: object = 1.0
    spin_drag: object = DEFAULT_SPIN_DRAG
    end_moment: object = 0.0
    twist_bc: str = "free"


OPTIONS = {"numerics": Numerics, "physics": Physics, "save": SaveAt, "kernel": Kernel, "rod": Rod}
_OWNER = {f.name: name for name, cls in OPTIONS.items() for f in fields(cls)}
assert len(_OWNER) == sum(len(fields(c)) for c in OPTIONS.values()), "option names must be unique"
_ALWAYS = ("numerics", "physics", "save", "kernel")      # engine.simulate's; "rod" where named (3D)


def split(**kw) -> dict:
    """Flat keywords -> {"numerics": Numerics, "physics": Physics, "save": SaveAt, "kernel": Kernel},
    and "rod": Rod where a Rod field is named (the 3D engine's; ``engine.simulate`` takes no rod)
    (unnamed fields keep their defaults).  An unknown keyword is a TypeError naming it."""
    parts = {name: {} for name in OPTIONS}
    for key, value in kw.items():
        if key not in _OWNER:
            raise TypeError(f"unknown simulate option {key!r}; known: {', '.join(sorted(_OWNER))}")
        parts[_OWNER[key]][key] = value
    return {name: OPTIONS[name](**vals) for name, vals in parts.items() if name in _ALWAYS or vals}
