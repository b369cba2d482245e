"""Convergence order and default accuracy against an independent tight-tolerance adaptive reference
(scipy LSODA on the dense numpy assembly of model.md, ``warp_filament.reference``)."""
import numpy as np
import pytest

from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import Numerics, RunParams, SaveAt
from warp_filament.reference import solve_reference
from warp_filament.scene import Scene, initial_states
from warp_filament import api

N_TIMES = 11


@pytest.fixture(scope="module")
def references():
    """(scene, reference q (11, N+2), reference f (11, 4)) for scenes away from coexistence zones."""
    out = {}
    for bu, a, c in [(10.0, 0.5, 1.0), (100.0, 0.0, 0.0), (0.1, 1.0, 100.0)]:
        sc = Scene(bu=bu, a=a, clamp=c or None, seed=0)
        th, x1 = initial_states(sc)
        q0 = np.concatenate([x1[0], th[0, :1], np.diff(th[0])])
        rtol = 1e-10 if bu == 10.0 else 1e-9     # the convergence scene needs the lower error floor
        q, f = solve_reference(q0, 30, sc.gamma, bu, a, c, np.linspace(0, sc.t_end, N_TIMES), rtol=rtol)
        out[(bu, a, c)] = (sc, q, f)
    return out


def errors(result, q_ref, f_ref):
    """(max final node distance / L, max |f_0x - ref| over the last 90 % / max |ref f_0x|)."""
    pos = np.abs(nodes(result.q[0, -1]) - nodes(q_ref[-1])).max()
    late = slice(1, None)        # records at tau = 0.1 .. 1
    force = np.abs(result.forces[0, late, 0] - f_ref[late, 0]).max() / np.abs(f_ref[late, 0]).max()
    return pos, force


@pytest.mark.parametrize("scheme, order", [("bdf2", 2), ("bdf3", 3)])
def test_scheme_converges_at_its_order(references, scheme, order):
    sc, q_ref, f_ref = references[(10.0, 0.5, 1.0)]
    th, x1 = initial_states(sc)
    errs = []
    for steps, m in [(250, 8), (500, 16), (1000, 32)]:     # halve every step, uniform and geometric
        r = simulate(th, x1, RunParams(sc.bu, sc.a, sc.clamp, sc.gamma, sc.t_end),
                     numerics=Numerics(scheme=scheme, steps=steps, growth_m=m, first_step=api.first_step(sc)),
                     save=SaveAt(times=N_TIMES), device="cpu")
        assert r.status[0] == 0
        errs.append(errors(r, q_ref, f_ref)[0])
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > order - 0.5), (errs, rates)


@pytest.mark.parametrize("key", [(10.0, 0.5, 1.0), (100.0, 0.0, 0.0), (0.1, 1.0, 100.0)])
def test_default_settings_meet_accuracy_targets(references, key):
    """Final nodes within 1e-3 L and f_0x within 1 % (of its max) over the last 90 % of the run."""
    sc, q_ref, f_ref = references[key]
    r = api.run(Scene(**{**sc.to_dict(), "output_times": N_TIMES}), device="cpu")
    assert r.status[0] == 0
    pos, force = errors(r, q_ref, f_ref)
    assert pos < 1e-3 and force < 1e-2, (pos, force)
