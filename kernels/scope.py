"""The compile-time scope a variant's Newton step and kernels close over: the constants of ``Ctx``,
the switches, the parameter structs, the term and solver functions and the effects' folded
residuals.  ``step_scope`` builds it once per variant; every factory of ``newton.py`` and
``records.py`` binds its names (``unpack``) so that its ``wp.func`` bodies see them as closure
variables.
"""
from types import SimpleNamespace

from .compose import fold_check, fold_prepare, fold_residual, fold_start, fold_total
from .params import HISTORY, packs
from .status import STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR

NAMES = ('S', 'V2', 'V4', 'n', 'h', 'half', 'third', 'zero', 'one', 'two', 'MOD', 'sw', 'tiny', 'M', 'H', 'OK',
         'NEWTON', 'NONFINITE', 'SINGULAR', 'PROT', 'FORCES', 'FREE', 'FLOW', 'REUSE', 'FUSED', 'UNIQUE', 'pk',
         'Grid', 'Runs', 'State', 'Scratch', 'Effects', 'Newton', 'drag_f', 'torque', 'constraint', 'targets',
         'proximal_x', 'at_record', 'factor_rates', 'factor_step', 'solve', 'newton_sweep', 'RATE_SWEEP', 'START',
         'TOTAL', 'CHECK', 'PREP', 'RATE_RES', 'STEP_RES', 'ctx')


def step_scope(ctx, *, drag, drive, torques, forces, solver):
    """The scope of a variant.  drag, drive: term namespaces; torques: ``newton.make_torques``;
    forces: the effect terms with a residual, in registry order, and their hooks (each
    ``residual(x_k, k, cs, sn, dtq, ctc, cpar, r)``, ``in_rates``: also in the rate solve; optional
    ``prepare(cs, sn, ctc, cpar, r)``; optional ``total(cpar)``: its total force on the filament,
    summed into ``TOTAL``, which the free-end rows and the rate solve's end forces subtract; optional
    ``start(eff, seed, s, dt, gm, hist, slot, dtq, r)``: forces drawn at the start of each step,
    their total force returned (``START``: the free-end rows subtract it); optional
    ``check(th, cs, sn, ctc, cpar, r)``: a status code for the converged step, STATUS_OK to accept it
    (``CHECK``)); solver: a solver namespace (``solvers``)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, sw, tiny = ctx.module, ctx.sw, ctx.tiny
    M = n + 2
    H = HISTORY
    OK, NEWTON, NONFINITE, SINGULAR = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR
    PROT, FORCES, FREE, FLOW = sw.protocol, sw.forces, sw.free, sw.flow
    REUSE = sw.reuse_jacobian
    FUSED = sw.fused              # chain.newton_sweep (the builder keeps it only where the effects allow)
    UNIQUE = {"enable_backward": False}    # each kernel in its own module, named by its content hash
    pk = packs(ctx.precision)
    Grid, Runs, State, Scratch, Effects, Newton = pk.Grid, pk.Runs, pk.State, pk.Scratch, pk.Effects, pk.Newton
    drag_f, torque = drag.drag, torques.torque
    constraint, targets, proximal_x, at_record = drive.constraint, drive.targets, drive.proximal_x, drive.at_record
    factor_rates, factor_step, solve = solver.factor_rates, solver.factor_step, solver.solve
    newton_sweep = getattr(solver, "newton_sweep", None)
    # the fused variants' rate solve (init's lam, the records' forces): four passes (chain.rate_sweep)
    RATE_SWEEP = getattr(solver, "rate_sweep", None) if FUSED else None
    PREP = fold_prepare(ctx, [t.prepare for t in forces if hasattr(t, "prepare")], "effects_prepare")
    RATE_RES = fold_residual(ctx, [t.residual for t in forces if t.in_rates], "effects_rate_residual")
    STEP_RES = fold_residual(ctx, [t.residual for t in forces], "effects_step_residual")
    TOTAL = fold_total(ctx, [t.total for t in forces if hasattr(t, "total")], "effects_total")
    START = fold_start(ctx, [t.start for t in forces if hasattr(t, "start")], "effects_start")
    CHECK = fold_check(ctx, [t.check for t in forces if hasattr(t, "check")], "effects_check")

    return SimpleNamespace(**{k: v for k, v in locals().items() if k in NAMES})


def unpack(sc) -> tuple:
    """The names of ``NAMES`` from a scope, in that order."""
    return tuple(getattr(sc, k) for k in NAMES)
