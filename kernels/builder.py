"""Builder: the kernels of one variant, composed from the terms a batch asks for.

``build(n, precision, **switches)`` picks the terms of the switched-on effects from the registry
(``warp_filament.effects.EFFECTS``: each effect names its term module under ``terms/`` and its role),
composes them with the always-on terms (drag, elasticity, drive and end constraint, the flow's
relative velocity), one solver (``solvers/``) and the BDF Newton step (``newton.py``).  An effect
that is off is not compiled.  Every variant has its own Warp module (``variant_module``).
"""
import functools
import hashlib
import importlib

import warp as wp

from warp_filament import effects as registry

from .context import Ctx
from .newton import make_newton, make_torques
from .solvers import chain as chain_solver
from .solvers import dense_lu
from .solvers import onchip as onchip_solver
from .terms.drag import make_drag
from .terms.drive import make_drive
from .terms.elasticity import make_elasticity
from .terms.flow import make_flow

wp.set_module_options({"enable_backward": False})

SOLVERS = {"chain": chain_solver, "dense": dense_lu}      # name -> module: make_solver(ctx, ...), factor_shape
assert tuple(SOLVERS) == registry.SOLVERS


def factor_shape(n: int, solver: str) -> tuple:
    """Shape (without the run axis) of the per-run factor storage ``jac`` of a solver."""
    return SOLVERS[solver].factor_shape(n)


def variant_module(family: str = __name__, options: dict | None = None, **variant):
    """The Warp module of one kernel variant (keywords of ``build``, or of ``rod3d.build`` with
    ``family`` its module name), named by its switches; ``options``: more Warp module options.

    Every variant gets a module of its own: kernels built in closures otherwise all join one module,
    which then recompiles every variant built so far in the process at each new one (its generated
    code, and Warp's CPU compile time, grow with the number of variants: measured 3.2 s for a
    variant alone against 9.7 s as the eighth of a process).  The module's name holds N, the
    precision and a digest of all the switches."""
    tag = "_".join(f"{k}{int(v) if isinstance(v, bool) else v}" for k, v in sorted(variant.items()))
    digest = hashlib.sha1(tag.encode()).hexdigest()[:12]           # the same in every process
    mod = wp.get_module(f"{family}.n{variant['n']}_{variant['precision']}_{digest}")
    wp.set_module_options({"enable_backward": False, **(options or {})}, module=mod)   # no adjoints, as above
    return mod


def _effect_terms(ctx, on):
    """{effect name: (role, term namespace)} of the switched-on effects that have a term module."""
    return {e.name: (e.role, _term(ctx, e.term)) for e in registry.EFFECTS if e.term and on[e.switch]}


def _term(ctx, name):
    """The namespace of the term module terms/<name>.py (its factory make_<name>); a dotted name is
    a module path of its own (an effect defined outside the package), factory make_<last part>."""
    mod = importlib.import_module(name if "." in name else f"{__package__}.terms.{name}")
    return getattr(mod, f"make_{name.rsplit('.', 1)[-1]}")(ctx)


@functools.lru_cache(maxsize=None)
def build(n: int, precision: str = "float64", reuse_jacobian: bool = True, closed_jacobian: bool = True,
          solver: str = "chain", fused: bool = False, storage: str = "global", block: int = 0,
          solve_precision: str | None = None, **switches):
    """Kernels specialised for ``n`` segments, a precision and the effect switches (keywords: the
    ``switch`` names of ``warp_filament.effects.EFFECTS``, e.g. clamp, protocol, forces, free, flow,
    thermal, contact, body, each defaulting to its entry's ``switch_default``; each False compiles its
    effect out; an unknown one is a TypeError: ``effects.build_switches``).  Returns a namespace with ``init``,
    ``advance`` and ``record`` kernels (arguments: the structs of ``params.packs``), ``scalar``,
    ``n``, ``contact``, ``storage``, ``block``.

    ``reuse_jacobian``: simplified Newton, the factors of a step's first iterate are kept while
    successive corrections shrink by at least ``newton_keep`` (refactored otherwise); False
    refactors on every iteration (full Newton).  ``closed_jacobian`` (dense only): the drag
    Jacobian in one closed-form O(N^2) pass; False column by column with N tangent passes (the
    reference).  ``solver``: "chain" (``solvers/chain.py``, O(N)) or "dense" (``solvers/dense_lu.py``,
    LU with partial pivoting, O(N^3)).  ``forces``: the record kernel solves the rate system for the
    contact forces (False: recorded as NaN).  Which solver and scheme each effect needs is the
    registry's (``effects.kernel_rules``).  ``fused`` (chain solver, effects the fused sweep takes):
    each Newton iteration is one ``chain.newton_sweep`` (three passes over the links) instead of
    separate passes, and the rate solve of ``init`` and ``record`` is ``chain.rate_sweep``.
    ``storage`` (fused chain only): "global" keeps the per-link vectors in global arrays; "shared"
    (the on-chip kernel, ``solvers/onchip.py``) keeps a run's elimination factors and
    back-substitution vector in dynamic shared memory for all the steps of a launch, ``block`` runs
    per CUDA block (0: the largest of ONCHIP_BLOCKS that fits; launch with ``k.block``); where they
    do not fit, the global fused kernel is built instead (``k.storage`` says which).
    ``solve_precision`` (on-chip, float64 state): "float32" runs the Newton step's linear algebra in
    float32, the residual and theta in float64 (``onchip.make_onchip``); None: the state precision.
    """
    on = registry.build_switches(**switches)
    if storage not in ("global", "shared"):
        raise ValueError(f"storage must be 'global' or 'shared', got {storage!r}")
    if solve_precision not in (None, "float64", "float32"):
        raise ValueError(f"solve_precision must be None, 'float64' or 'float32', got {solve_precision!r}")
    if solve_precision != "float32" or precision != "float64" or storage != "shared":
        solve_precision = None             # the linear algebra in the state precision
    if storage == "shared":
        fits = onchip_solver.onchip_block(n, precision) if block == 0 else (
            block if block * onchip_solver.onchip_bytes(n, precision) <= onchip_solver.ONCHIP_SMEM_MAX else 0)
        fusable = registry.fusable(solver, on)
        same = dict(n=n, precision=precision, clamp=on["clamp"], reuse_jacobian=reuse_jacobian,
                    closed_jacobian=closed_jacobian, solver=solver, **{k: v for k, v in on.items() if k != "clamp"})
        if not fusable or fits == 0:         # fallback: the global-memory (fused) kernel
            return build(**same, fused=fusable or fused)
        if (fits, fused) != (block, True):
            return build(**same, fused=True, storage="shared", block=fits, solve_precision=solve_precision)
        named = dict(fits=fits, fusable=fusable, same=same)     # in the module name, as they always were
    else:
        block = 0
        named = {}
    fused = bool(fused) and registry.fusable(solver, on)        # the fused sweep takes only fusable effects
    variant = dict(n=n, precision=precision, reuse_jacobian=reuse_jacobian, closed_jacobian=closed_jacobian,
                   solver=solver, **on, fused=fused, storage=storage, block=block, **named,
                   solve_precision=solve_precision)
    if not solve_precision:
        del variant["solve_precision"]       # module names (and kernel caches) as before the option
    for e in registry.EFFECTS:               # an effect added later names its module only when on
        if not e.always_named and not on[e.switch]:
            del variant[e.switch]
    registry.kernel_rules(solver, on)
    if solver not in SOLVERS:
        raise ValueError(f"integrator.solver: unknown solver {solver!r}; choose one of {tuple(SOLVERS)}")
    ctx = Ctx(n, precision, variant_module(**variant), **{k: v for k, v in {**variant, **on}.items()
                                                           if k not in ("n", "precision")})
    flow_t = make_flow(ctx)          # always: without the effect, the plain velocity
    drag = make_drag(ctx, flow_t)
    drive = make_drive(ctx)
    effect_terms = _effect_terms(ctx, on)
    torques = make_torques(ctx, [make_elasticity(ctx)] + [t for role, t in effect_terms.values() if role == "torque"])
    forces_t = [t for role, t in effect_terms.values() if role == "force"]
    if fused and forces_t:           # the fused sweeps take the joint torques only, no force term or its hooks
        raise ValueError(f"effects {[t.name for t in forces_t]} add generalised forces, which the fused chain "
                         "sweep does not take: their registry entries need fusable=False")
    sol = SOLVERS[solver].make_solver(ctx, drag=drag, flow=flow_t, torques=torques, forces=forces_t)
    kn = make_newton(ctx, drag=drag, drive=drive, torques=torques, forces=forces_t, solver=sol)

    class Kernels:
        pass

    k = Kernels()
    k.init, k.advance, k.record, k.scalar, k.n, k.contact = kn.init, kn.advance, kn.record, ctx.S, n, on["contact"]
    k.storage, k.block = storage, block
    # the global kernels' Newton predictor takes grid.cpx / npred (with a retry from cpred); the
    # on-chip step loop takes the scheme's cpred only (docs/performance.md)
    k.extended_predictor = storage != "shared"
    if storage == "shared":
        solve = None
        if solve_precision:                  # float32 linear algebra: its pieces in a module of their own
            c32 = Ctx(n, "float32", variant_module(**variant, part="solve"), **ctx.sw.__dict__)
            t32 = make_torques(c32, [make_elasticity(c32)] + [t for role, t in _effect_terms(c32, on).values()
                                                              if role == "torque"])
            flow32 = make_flow(c32)
            solve = (c32, chain_solver.make_solver(c32, drag=make_drag(c32, flow32), flow=flow32, torques=t32), t32)
        k.advance = onchip_solver.make_onchip(ctx, sol, drive, torques, block=block, solve=solve).advance
    k.solve_precision = solve_precision or precision
    return k
