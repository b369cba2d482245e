"""Effects: the optional physics and outputs a scene can switch on; the one registry that drives
the code.

Each ``Effect`` says where a scene turns it on (its TOML table and keys, merged into
``scene.TOML_KEYS``), its compile-time switch (a keyword of ``kernels.builder.build``: an effect that
is off is not in the kernel at all), the kernel term module that implements it (``kernels/terms/``,
composed by the builder according to its role), which solvers and schemes it needs (the rules
checked by ``validate.effect_rules`` for scenes and engine calls, and by the builder), whether the
fused chain sweep takes it, and how its parameters are packed for the kernels (``pack``: the
``Effects`` struct of ``kernels.params``).  An effect with parameters of its own also owns:

- ``fields`` (``SceneField``): its ``Scene`` fields (name, TOML key, default, the scene-side bounds
  that ``scene.validate`` checks, its docs/scenes.md line), ``on_table`` (defaults set by its table's
  presence), ``props`` (Scene properties, e.g. ``Scene.body_force``), ``three_d`` (the refusal of
  ``scene._validate_3d``);
- ``param`` (``Param``): its ``options.Physics`` field (the engine keyword), how a Scene maps to it
  (``api.simulate_kwargs``, ``kernel_switches``) and its engine-side check (``engine_args``);
- kernel hooks in its term module: ``residual``, ``jacobian`` (dense), ``prepare``, ``total(cpar)``,
  its total force, which ``kernels/newton.py`` and ``records.py`` subtract wherever a total force
  enters (free-end rows, the rate solve's end forces), ``start``, forces drawn at the start of each
  step (thermal noise), and ``check``, a status for each converged step (steric contact's
  crossing); each is composed by ``kernels/compose.py`` and compiled in only where a term has one.

``scene.Scene`` and ``options.Physics`` are frozen dataclasses built from this registry when the
package is imported.  Adding an effect: one term module and one entry here (``tests/test_registry.py``
adds a toy one that no other file names).  The clamp, the drive protocol, the force output and free
ends keep their fields in the base model (per-run C, the drive and output rules they share).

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
class SceneField:
    """A ``Scene`` field an effect owns: its name, TOML key ("table.key"), default, type (as the
    dataclass annotation), the scene-side check (``validate.number`` bounds on a given value: lo, hi
    (a number or a function of N), lo_open) and its line of docs/scenes.md (``scene_doc.KEYS``:
    unit, allowed values, default text, meaning)."""
    name: str
    toml: str
    default: object = None
    type: str = "float | None"
    lo: float | None = None
    hi: object = None
    lo_open: bool = False
    doc: tuple = ("-", "", None, "")

    def check_bounds(self, n: int) -> dict:
        """The ``validate.number`` keywords of this field for N = n."""
        return dict(lo=self.lo, hi=self.hi(n) if callable(self.hi) else self.hi, lo_open=self.lo_open)


@dataclass(frozen=True)
class Param:
    """The ``options.Physics`` field an effect owns (one value for the batch): its name (also the
    ``engine.simulate`` keyword and the key ``switches`` / ``pack`` read), default, type, its line of
    the Physics docstring, how a Scene maps to it (``from_scene``: ``api.simulate_kwargs``,
    ``kernel_switches``) and its engine-side check (``check(value, n)`` -> the converted value or
    SceneError: ``engine_args._physics_args``)."""
    name: str
    default: object = None
    type: str = "object"
    doc: str = ""
    from_scene: Callable = lambda scene: None
    check: Callable = lambda value, n: value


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
    fields: tuple = ()       # SceneField: the Scene fields it owns (their TOML keys join ``toml``)
    on_table: dict = field(default_factory=dict)   # Scene field -> value set when its TOML table is present
    props: dict = field(default_factory=dict)      # Scene property name -> function of the scene
    param: Param | None = None                     # its options.Physics field
    three_d: str | None = None                     # the 3D refusal ("[table] is not available ... (why)")
    switch_default: bool = False                   # the switch's default in kernels.builder.build
    always_named: bool = False                     # module names hold the switch even when off

    def __post_init__(self):
        toml = {table: dict(keys) for table, keys in self.toml.items()}
        for f in self.fields:
            table, key = f.toml.split(".")
            toml.setdefault(table, {})[key] = f.name
        object.__setattr__(self, "toml", toml)

    @property
    def solvers(self) -> tuple:
        return next((n.values for n in self.needs if n.what == "solver"), SOLVERS)

    @property
    def table(self) -> str:
        """The TOML table of its own fields (the first one's)."""
        return self.fields[0].toml.split(".")[0] if self.fields else next(iter(self.toml), "")


def _flow_on(kw) -> bool:
    flow = kw.get("flow")
    return flow is not None and bool(np.any(np.asarray(flow, dtype=float) != 0.0))


_CHAIN = "{key} needs integrator.solver = 'chain'"


def _check_flow(flow, n):
    from .engine_args import array
    from .validate import SceneError

    if flow is not None:
        flow = array("flow (velocity gradient ((gxx, gxy), (gyx, gyy)))", flow, (2, 2))
        if not np.all(np.isfinite(flow)):
            raise SceneError(f"flow must be finite, got {flow.tolist()}")
    return flow


def _check_kt(kt, n):
    from .validate import number

    return 0.0 if kt is None else number("thermal.kt", kt, lo=0.0)


def _check_contact(contact, n):
    from .engine_args import _short
    from .validate import SceneError, number

    if contact is not None:
        try:
            c_range, c_strength = contact
        except (TypeError, ValueError):
            raise SceneError(f"contact must be (range, strength), got {_short(contact)}") from None
        contact = (number("contact.range", c_range, lo=0.0, lo_open=True, hi=1.0 / n),
                   number("contact.strength", c_strength, lo=0.0, lo_open=True))
    return contact


def _check_body(body, n):
    from .engine_args import array
    from .validate import SceneError

    if body is not None:
        body = array("body_force (fx, fy)", body, (2,))
        if not np.all(np.isfinite(body)):
            raise SceneError(f"body_force must be finite, got {body.tolist()}")
        body = tuple(float(v) for v in body)
    return body


def _flow_gradient(s):
    """((gxx, gxy), (gyx, gyy)) of the background flow u = G x, or None when there is none."""
    if s.shear is None and s.extension is None:
        return None
    e, g = s.extension or 0.0, s.shear or 0.0
    return ((e, g), (0.0, -e))


def _contact(s):
    """(range, strength) of the steric repulsion (defaults 0.5 / N and 1), or None when off."""
    if s.contact_range is None and s.contact_strength is None:
        return None
    return (0.5 / s.n_segments if s.contact_range is None else s.contact_range,
            1.0 if s.contact_strength is None else s.contact_strength)


def _body_force(s):
    """(fx, fy) of the uniform body force per unit length (E_b / L^3), or None when there is none."""
    if s.body_fx is None and s.body_fy is None:
        return None
    return (s.body_fx or 0.0, s.body_fy or 0.0)

EFFECTS = (
    Effect("clamp", "[clamp] c", "clamp", "torque -C theta_1 at the proximal end",
           "tests/test_physics.py::test_compressive_force_approaches_euler_load_at_low_bu",
           on=lambda kw: bool(kw["clamp_on"]), scene_on=lambda s: s.clamp is not None,
           toml={"clamp": {"c": "clamp"}}, term="clamp", role="torque", always_named=True),
    Effect("drive protocol", "drive.protocol, drive.protocol_time", "protocol",
           "end speeds (1 -+ a) Bu p(tau): ramp, hold, oscillate (drive.py)", "tests/test_drive.py",
           on=lambda kw: kw.get("protocol", "constant") != "constant", scene_on=lambda s: s.protocol != "constant",
           toml={"drive": {"protocol": "protocol", "protocol_time": "protocol_time"}}, always_named=True),
    Effect("contact forces", "output.forces", "forces",
           "record kernel solves the rate system for (f_0, f_N) at every record",
           "tests/test_physics.py::test_energy_balance_and_contact_forces",
           on=lambda kw: bool(kw.get("forces", True)), scene_on=lambda s: bool(s.output_forces),
           toml={"output": {"forces": "output_forces"}}, switch_default=True, always_named=True),
    Effect("free ends", "drive.ends = 'free'", "free",
           "no end constraint and no drive: x_1 integrated, total force zero", "tests/test_flow_thermal.py",
           on=lambda kw: kw.get("ends", "driven") == "free", scene_on=lambda s: s.ends == "free",
           key=lambda scene=None: "drive.ends = 'free'", toml={"drive": {"ends": "ends"}},
           needs=(Need("solver", ("chain",), _CHAIN),), fusable=False, always_named=True),
    Effect("background flow", "[flow] shear, extension", "flow",
           "drag on the velocity relative to u = G x", "tests/test_flow_thermal.py::test_rigid_rod",
           on=_flow_on, scene_on=lambda s: s.shear is not None or s.extension is not None,
           key=lambda scene=None: "flow" if scene is None else (
               "flow.shear" if scene.shear is not None else "flow.extension"),
           fields=(SceneField("shear", "flow.shear", doc=(
                       "1 / tau", "finite; chain solver", "off (0 when only extension is given)",
                       "background flow u = (extension x + shear y, -extension y)")),
                   SceneField("extension", "flow.extension", doc=(
                       "1 / tau", "finite; chain solver", "off (0 when only shear is given)",
                       "extension rate of the background flow"))),
           props={"flow_gradient": _flow_gradient},
           param=Param("flow", doc="``flow`` ((gxx, gxy), (gyx, gyy)) of u = G x (1/tau)",
                       from_scene=lambda s: s.flow_gradient, check=_check_flow),
           three_d="no background flow in 3D",
           needs=(Need("solver", ("chain",), _CHAIN),), fusable=False, always_named=True,
           pack=lambda kw: {"flw": np.zeros(4) if kw.get("flow") is None
                            else np.asarray(kw["flow"], dtype=np.float64).reshape(4)}),
    Effect("thermal noise", "[thermal] kt", "thermal",
           "Brownian forces with the RFT drag's covariance (implicit Euler)",
           "tests/test_flow_thermal.py::test_equipartition",
           on=lambda kw: bool(kw.get("kt")) and kw["kt"] > 0.0, scene_on=lambda s: s.kt is not None,
           key=lambda scene=None: "thermal.kt", term="thermal", role="force",
           fields=(SceneField("kt", "thermal.kt", lo=0.0, lo_open=True, doc=(
               "kT L / E_b", "> 0; needs scheme bdf1 and the chain solver", "off",
               "temperature of the Brownian forces")),),
           param=Param("kt", 0.0, "float", "``kt`` (kT L / E_b; bdf1)", from_scene=lambda s: s.kt or 0.0,
                       check=_check_kt),
           three_d="no thermal noise in 3D", always_named=True,
           needs=(Need("scheme", ("bdf1",), "{key}: [thermal] needs integrator.scheme = 'bdf1' (Brownian "
                       "increments of implicit Euler)"), Need("solver", ("chain",), _CHAIN)), fusable=False,
           pack=lambda kw: {"kt": float(kw.get("kt") or 0.0)}),
    Effect("steric contact", "[contact] range, strength", "contact",
           "repulsion between interior nodes and segments more than one link away (dense solver)",
           "tests/test_contact.py", on=lambda kw: kw.get("contact") is not None,
           scene_on=lambda s: s.contact_range is not None or s.contact_strength is not None,
           key=lambda scene=None: "contact.range" if scene is None or scene.contact_range is not None
           else "contact.strength",
           fields=(SceneField("contact_range", "contact.range", lo=0.0, lo_open=True, hi=lambda n: 1.0 / n, doc=(
                       "L", "(0, 1 / N]; dense solver", "0.5 / N when [contact] is present",
                       "range delta of the steric repulsion between distant links")),
                   SceneField("contact_strength", "contact.strength", lo=0.0, lo_open=True, doc=(
                       "E_b / L", "> 0; dense solver", "1.0 when [contact] is present",
                       "strength eps: U = eps (delta / d - 1)^2"))),
           on_table={"contact_strength": 1.0}, props={"contact": _contact},
           param=Param("contact", doc="``contact`` (range L, strength E_b / L; dense solver)",
                       from_scene=lambda s: s.contact, check=_check_contact),
           three_d="no steric contact in 3D", term="contact", role="force", fusable=False, always_named=True,
           needs=(Need("solver", ("dense",), "{key}: [contact] needs integrator.solver = 'dense' (the steric "
                       "forces couple distant links, which the chain elimination cannot take)"),),
           pack=lambda kw: {"cpar": np.zeros(4) if kw.get("contact") is None
                            else np.r_[np.asarray(kw["contact"], dtype=np.float64), 0.0, 0.0]}),
    Effect("body force", "[body_force] fx, fy", "body",
           "uniform force per unit length on every link (gravity, an electric field), E_b / L^3",
           "tests/test_body_force.py", on=lambda kw: kw.get("body_force") is not None,
           scene_on=lambda s: s.body_fx is not None or s.body_fy is not None,
           key=lambda scene=None: "body_force",
           fields=(SceneField("body_fx", "body_force.fx", doc=(
                       "E_b / L^3", "finite", "off (0 when only fy is given)",
                       "uniform force per unit length along x (gravity, an electric field)")),
                   SceneField("body_fy", "body_force.fy", doc=(
                       "E_b / L^3", "finite", "off (0 when only fx is given)", "the same along y"))),
           props={"body_force": _body_force},
           param=Param("body_force", doc="``body_force`` (fx, fy) per unit length (E_b / L^3)",
                       from_scene=lambda s: s.body_force, check=_check_body),
           three_d="no body force in 3D", term="body", role="force", fusable=False,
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
    keywords: every effect's parameters, zeros when it is off.  Effects sharing an array (``cpar``:
    contact 0:2, body force 2:4) add theirs; a new effect may take slots past the others' (a longer
    array: the shorter ones are padded with zeros)."""
    out = {}
    for e in EFFECTS:
        if e.pack is not None:
            for key, value in e.pack(kw).items():     # effects sharing an array fill their own slots
                if key in out and np.ndim(value):           # a longer array: an effect's slots past the others'
                    a, b = np.asarray(out[key], dtype=np.float64), np.asarray(value, dtype=np.float64)
                    if a.shape != b.shape:
                        a, b = (np.pad(x, (0, max(a.size, b.size) - x.size)) for x in (a, b))
                    out[key] = a + b
                else:
                    out[key] = value if key not in out else out[key] + value
    return out


def build_switches(**kw) -> dict:
    """The switches of ``kernels.builder.build`` (switch -> value, in registry order): those given,
    the others their entry's ``switch_default``; an unknown switch is a TypeError naming it."""
    known = {e.switch: e.switch_default for e in EFFECTS}
    unknown = [k for k in kw if k not in known]
    if unknown:
        raise TypeError(f"build: unknown effect switch(es) {', '.join(map(repr, unknown))}; known: "
                        f"{', '.join(known)}")
    return {k: kw.get(k, default) for k, default in known.items()}


def params() -> tuple:
    """The ``Param`` (options.Physics field) of every effect that has one, in registry order."""
    return tuple(e.param for e in EFFECTS if e.param is not None)


def scene_fields() -> tuple:
    """The ``SceneField`` of every effect, in registry order."""
    return tuple(f for e in EFFECTS for f in e.fields)


def scene_params(scene) -> dict:
    """The Physics fields of the effects that own one, as a scene sets them (``Param.from_scene``)."""
    return {p.name: p.from_scene(scene) for p in params()}


def kernel_switches(scene) -> dict:
    """``switches`` for a scene (switch -> bool): what its batches compile in."""
    return switches(clamp_on=scene.clamp is not None, protocol=scene.protocol, forces=scene.output_forces,
                    ends=scene.ends, **scene_params(scene))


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
