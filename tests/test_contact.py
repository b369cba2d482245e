"""Steric self-contact (effect "steric contact"): forces against the independent dense assembly,
energy balance through contact events, and no crossing of interior segments ever."""
import numpy as np
import pytest

from conftest import noise_state
from warp_filament.classify import self_crossings
from warp_filament.diagnostics import elastic_energy, nodes
from warp_filament.effects import enabled
from warp_filament.engine import simulate
from warp_filament.options import Numerics, Physics, RunParams, SaveAt
from warp_filament.reference import dissipation, pair_gaps, rates, steric
from warp_filament.scene import Scene, SceneError, scene_from_dict

N = 30
CONTACT = (0.5 / N, 1.0)           # the scene defaults: range h / 2, strength 1


def interior_crossings(q):
    """Proper crossings among segments 2..N-1 (those the contact acts on), per state of q (..., N+2)."""
    return self_crossings(nodes(q)[..., 1:N, :])


def test_scene_contact_table_and_validation():
    on = scene_from_dict({"drive": {"bu": 10.0}, "contact": {}, "integrator": {"solver": "dense"}})
    assert on.contact == CONTACT and "steric contact" in enabled(on)
    assert "steric contact" not in enabled(Scene(bu=10.0))
    with pytest.raises(SceneError, match="solver = 'dense'"):
        scene_from_dict({"drive": {"bu": 10.0}, "contact": {"range": 0.01}})
    with pytest.raises(SceneError, match="contact.range"):
        Scene(bu=10.0, solver="dense", contact_range=0.05)            # > 1/N: neighbours would touch
    with pytest.raises(SceneError, match="contact.strength"):
        Scene(bu=10.0, solver="dense", contact_strength=-1.0)
    with pytest.raises(SceneError, match="unknown key contact.radius"):
        scene_from_dict({"drive": {"bu": 10.0}, "contact": {"radius": 0.01}, "integrator": {"solver": "dense"}})


def test_contact_forces_match_the_reference_and_energy_balance_holds():
    """Through the contact event where the ends pass each other at Bu = 10: the recorded end forces
    equal the independent dense assembly with steric node forces at every record, and
    d(E_elastic + U_steric)/dt = P - D integrates to the energy change."""
    bu = 10.0
    th, x1 = noise_state(seed=2)
    r = simulate(th, x1, RunParams(bu, 0.0, 0.0, 0.5, 0.9 / bu), numerics=Numerics(steps=8000, solver="dense"),
                 physics=Physics(contact=CONTACT), save=SaveAt(times=1601), device="cpu")
    assert r.status[0] == 0
    q, f, t = r.q[0], r.forces[0], r.t[0]
    e = elastic_energy(q)
    u = np.array([steric(nodes(qq), *CONTACT)[0] for qq in q])
    assert u.max() > 1e-3 * e.max()                 # the run does go through contact
    diss = np.empty(len(t))
    for j in range(len(t)):
        qdot, fref = rates(q[j], N, 0.5, bu, 0.0, 0.0, CONTACT)
        if j > 0:
            np.testing.assert_allclose(f[j], fref, rtol=1e-7, atol=1e-7 * np.abs(fref).max())
        diss[j] = dissipation(q[j], qdot, N, 0.5)
    assert diss[1:].min() >= 0.0
    power = (f[:, 0] - f[:, 2]) * bu
    lhs = (e + u)[-1] - (e + u)[80]
    rhs = np.trapezoid(power[80:] - diss[80:], dx=t[1] - t[0])
    scale = np.trapezoid(np.abs(power[80:]), dx=t[1] - t[0])
    assert abs(lhs - rhs) < 1e-3 * scale, (lhs, rhs, scale)


@pytest.mark.parametrize("bu, runs", [(10.0, 4), (100.0, 2)])
def test_interior_segments_never_cross_with_contact(bu, runs):
    """Loops need a self-crossing: without contact every run ends in one; with contact no two
    interior segments cross at any record, every run finishes, and no node comes closer to a
    segment than a fifth of the range."""
    rng = np.random.default_rng(7)
    th = np.cumsum(rng.normal(0.0, 1e-7, (runs, N)), axis=1)
    x1 = np.zeros((runs, 2))
    p = RunParams(bu, 0.0, 0.0, 0.5, 0.9 / bu)
    kw = dict(numerics=Numerics(steps=8000, solver="dense"), save=SaveAt(times=201), device="cpu")
    free = simulate(th, x1, p, **kw)
    assert np.all(free.status == 0) and np.all(interior_crossings(free.q[:, -1]) >= 1)
    r = simulate(th, x1, p, physics=Physics(contact=CONTACT), **kw)
    assert np.all(r.status == 0), r.status
    assert np.all(interior_crossings(r.q) == 0)
    closest = min(np.linalg.norm(pair_gaps(nodes(qq))[3], axis=1).min() for run in r.q for qq in run)
    assert closest > 0.2 * CONTACT[0], closest
