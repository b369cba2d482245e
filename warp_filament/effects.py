"""Effects: the optional physics and outputs a scene can switch on; the one registry that drives
the code.

Each ``Effect`` says where a scene turns it on (its TOML table and keys, merged into
``scene.TOML_KEYS``), its compile-time switch (a keyword of ``kernels.builder.build``: an effect that
is off is not in the kernel at all), the kernel term module that implements it (``kernels/terms/``,
composed by the builder according to its role), which solvers and schemes it needs (the rules
checked by ``validate.effect_rules`` for scenes and engine calls, and by the builder), whether the
fused chain sweep takes it, and how its parameters are packed for the kernels (``pack``: the
``Effects`` struct of ``kernels.params``).  Adding an effect: one term module and one entry here.

Not effects (always part of the base model, per-run numbers): Bu, the end asymmetry a, gamma,
t_final, the record cadence (output.times: kernel launches, not kernel code).  Fourier
amplitudes, self-crossings and energies are computed on the host from the records
(``fourier.py``, ``classify.py``, ``diagnostics.py``), not on the device.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

SOLVERS = ("chain", "dense")


@dataclass(frozen=True)
class Need:
    """A rule: the effect needs integrator.<what> (``"scheme"`` or ``"solver"``) among ``values``;
    ``message`` is the refusal, "{key}" replaced by the scene key that turned the effect on."""
    what: str
    values: tuple
    message: str


@dataclass(frozen=True)
class Effect:
    name: str
    scene_keys: str          # where a scene turns it on
    switch: str              # keyword of kernels.builder.build
    what: str
    test: str                # the test that checks its physics
    on: Callable             # engine.simulate keywords (dict) -> the switch (bool)
    scene_on: Callable       # Scene -> bool: the scene turns it on
    key: Callable = lambda scene=None: ""          # the scene key named in refusals (scene None: an engine call)
    toml: dict = field(default_factory=dict)       # TOML table -> {key: Scene field} it adds to the schema
    term: str | None = None  # its kernel term module kernels/terms/<term>.py (None: a switch inside the base terms)
    role: str = ""           # how the builder composes the term: "torque" (joint torque), "force" (generalised force)
    needs: tuple = ()        # Need rules
    fusable: bool = True     # compiled in the fused chain sweep and the on-chip kernel
    pack: Callable | None = None                   # engine keywords -> {Effects struct field: value}

    @property
    def solvers(self) -> tuple:
        return next((n.values for n in self.needs if n.what == "solver"), SOLVERS)


def _flow_on(kw) -> bool:
    flow = kw.get("flow")
    return flow is not None and bool(np.any(np.asarray(flow, dtype=float) != 0.0))


_CHAIN = "{key} needs integrator.solver = 'chain'"

EFFECTS = (
    Effect("clamp", "[clamp] c", "clamp", "torque -C theta_1 at the proximal end",
           "tests/test_physics.py::test_compressive_force_approaches_euler_load_at_low_bu",
           on=lambda kw: bool(kw["clamp_on"]), scene_on=lambda s: s.clamp is not None,
           toml={"clamp": {"c": "clamp"}}, term="clamp", role="torque"),
    Effect("drive protocol", "drive.protocol, drive.protocol_time", "protocol",
           "end speeds (1 -+ a) Bu p(tau): ramp, hold, oscillate (drive.py)", "tests/test_drive.py",
           on=lambda kw: kw.get("protocol", "constant") != "constant", scene_on=lambda s: s.protocol != "constant",
           toml={"drive": {"protocol": "protocol", "protocol_time": "protocol_time"}}),
    Effect("contact forces", "output.forces", "forces",
           "record kernel solves the rate system for (f_0, f_N) at every record",
           "tests/test_physics.py::test_energy_balance_and_contact_forces",
           on=lambda kw: bool(kw.get("forces", True)), scene_on=lambda s: bool(s.output_forces),
           toml={"output": {"forces": "output_forces"}}),
    Effect("free ends", "drive.ends = 'free'", "free",
           "no end constraint and no drive: x_1 integrated, total force zero", "tests/test_flow_thermal.py",
           on=lambda kw: kw.get("ends", "driven") == "free", scene_on=lambda s: s.ends == "free",
           key=lambda scene=None: "drive.ends = 'free'", toml={"drive": {"ends": "ends"}},
           needs=(Need("solver", ("chain",), _CHAIN),), fusable=False),
    Effect("background flow", "[flow] shear, extension", "flow",
           "drag on the velocity relative to u = G x", "tests/test_flow_thermal.py::test_rigid_rod",
           on=_flow_on, scene_on=lambda s: s.shear is not None or s.extension is not None,
           key=lambda scene=None: "flow" if scene is None else (
               "flow.shear" if scene.shear is not None else "flow.extension"),
           toml={"flow": {"shear": "shear", "extension": "extension"}},
           needs=(Need("solver", ("chain",), _CHAIN),), fusable=False,
           pack=lambda kw: {"flw": np.zeros(4) if kw.get("flow") is None
                            else np.asarray(kw["flow"], dtype=np.float64).reshape(4)}),
    Effect("thermal noise", "[thermal] kt", "thermal",
           "Brownian forces with the RFT drag's covariance (implicit Euler)",
           "tests/test_flow_thermal.py::test_equipartition",
           on=lambda kw: bool(kw.get("kt")) and kw["kt"] > 0.0, scene_on=lambda s: s.kt is not None,
           key=lambda scene=None: "thermal.kt", toml={"thermal": {"kt": "kt"}}, term="thermal", role="force",
           needs=(Need("scheme", ("bdf1",), "{key}: [thermal] needs integrator.scheme = 'bdf1' (Brownian "
                       "increments of implicit Euler)"), Need("solver", ("chain",), _CHAIN)), fusable=False,
           pack=lambda kw: {"kt": float(kw.get("kt") or 0.0)}),
    Effect("steric contact", "[contact] range, strength", "contact",
           "repulsion between interior nodes and segments more than one link away (dense solver)",
           "tests/test_contact.py", on=lambda kw: kw.get("contact") is not None,
           scene_on=lambda s: s.contact_range is not None or s.contact_strength is not None,
           key=lambda scene=None: "contact.range" if scene is None or scene.contact_range is not None
           else "contact.strength",
           toml={"contact": {"range": "contact_range", "strength": "contact_strength"}}, term="contact",
           role="force", fusable=False,
           needs=(Need("solver", ("dense",), "{key}: [contact] needs integrator.solver = 'dense' (the steric "
                       "forces couple distant links, which the chain elimination cannot take)"),),
           pack=lambda kw: {"cpar": np.zeros(4) if kw.get("contact") is None
                            else np.r_[np.asarray(kw["contact"], dtype=np.float64), 0.0, 0.0]}),
    Effect("body force", "[body_force] fx, fy", "body",
           "uniform force per unit length on every link (gravity, an electric field), E_b / L^3",
           "tests/test_body_force.py", on=lambda kw: kw.get("body_force") is not None,
           scene_on=lambda s: s.body_fx is not None or s.body_fy is not None,
           key=lambda scene=None: "body_force", toml={"body_force": {"fx": "body_fx", "fy": "body_fy"}},
           term="body", role="force", fusable=False,
           pack=lambda kw: {"cpar": np.zeros(4) if kw.get("body_force") is None
                            else np.r_[0.0, 0.0, np.asarray(kw["body_force"], dtype=np.float64)]}),
)


def switches(**kw) -> dict:
    """Compile-time switches of ``kernels.builder.build`` (switch -> bool) from ``engine.simulate``
    keywords: clamp_on, protocol, forces, ends, flow (2x2 or None), kt (0 / None: off), contact
    ((range, strength) or None)."""
    return {e.switch: e.on(kw) for e in EFFECTS}


def pack(**kw) -> dict:
    """The ``Effects`` struct fields of a batch (numpy arrays / floats, float64) from the same
    keywords: every effect's parameters, zeros when it is off."""
    out = {}
    for e in EFFECTS:
        if e.pack is not None:
            for key, value in e.pack(kw).items():     # effects sharing an array fill their own slots
                out[key] = value if key not in out else out[key] + value
    return out


def kernel_switches(scene) -> dict:
    """``switches`` for a scene (switch -> bool): what its batches compile in."""
    return switches(clamp_on=scene.clamp is not None, protocol=scene.protocol, forces=scene.output_forces,
                    ends=scene.ends, flow=scene.flow_gradient, kt=scene.kt, contact=scene.contact,
                    body_force=scene.body_force)


def enabled(scene) -> list[str]:
    """Names of the effects the scene compiles in."""
    on = kernel_switches(scene)
    return [e.name for e in EFFECTS if on[e.switch]]


def refusal(*, scheme: str, solver: str, on: dict, scene=None) -> str | None:
    """The first rule a batch breaks (its message), or None: scheme rules first, then solver rules,
    each in registry order.  on: switch -> bool; scene: names the keys in the message (None: an
    engine call)."""
    for what, value in (("scheme", scheme), ("solver", solver)):
        for e in EFFECTS:
            if on.get(e.switch):
                for need in e.needs:
                    if need.what == what and value not in need.values:
                        return need.message.format(key=e.key(scene))
    return None


def fusable(solver: str, on: dict) -> bool:
    """Whether the fused chain sweep (and the on-chip kernel) can take a batch: the chain solver
    and only effects marked fusable.  on: switch -> bool."""
    return solver == "chain" and all(e.fusable or not on.get(e.switch) for e in EFFECTS)


def kernel_rules(solver: str, on: dict) -> None:
    """The builder's check: ValueError with the rule's message when a switched-on effect needs
    another solver."""
    for e in EFFECTS:
        if on.get(e.switch):
            for need in e.needs:
                if need.what == "solver" and solver not in need.values:
                    raise ValueError(need.message.format(key=e.key()))
