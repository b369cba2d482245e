"""Drive protocols (effect drive.protocol): prescribed end motion, compress-and-hold relaxes to the
static elastica, the constant drive is unchanged, bad protocol settings are refused."""
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from warp_filament import Scene, run
from warp_filament.diagnostics import elastic_energy, nodes
from warp_filament.drive import displacement, speed
from warp_filament.scene import SceneError


@pytest.mark.parametrize("protocol, tp, t_final", [("ramp", 0.3, 0.5), ("hold", 0.4, 0.05), ("oscillate", 0.25, 0.4)])
def test_ends_follow_the_prescribed_motion(protocol, tp, t_final):
    """x_1(t) = (1 - a) Bu t_final D(tau) and the end-to-end distance shrinks by 2 Bu t_final D(tau)
    at every record, to round-off, for a = 0.3.  The update test (accept on the last correction): the
    default carried test leaves the end constraint off by up to the Newton tolerance (measured
    2.9e-13 L with ramp and oscillate)."""
    bu, a = 2.0, 0.3
    sc = Scene(bu=bu, a=a, t_final=t_final, protocol=protocol, protocol_time=tp, runs=2, output_times=41,
               newton_test="update")
    r = run(sc, device="cpu")
    assert np.all(r.status == 0)
    x = nodes(r.q)
    d = displacement(protocol, tp, r.tau)
    np.testing.assert_allclose(x[..., 0, 0], np.broadcast_to((1 - a) * bu * t_final * d, (2, d.size)), rtol=0, atol=1e-13)
    e2e = x[..., -1, :] - x[..., 0, :]
    np.testing.assert_allclose(e2e[..., 0], e2e[:, :1, 0] - 2 * bu * t_final * d, rtol=0, atol=1e-13)
    np.testing.assert_allclose(e2e[..., 1] - e2e[:, :1, 1], 0.0, rtol=0, atol=1e-13)
    # the drive really is time dependent: the speed profile is not constant over the records
    assert np.ptp(speed(protocol, tp, r.tau)) > 0.5


def test_compress_and_hold_relaxes_to_the_static_elastica():
    """Bu = 1: compress by 0.1 L, then hold the ends for 0.95 t_final.  The filament relaxes to the
    pinned-pinned elastica of that end shortening: the compressive force equals the exact elastica
    load 4 K(m)^2 (2 (1 - E(m)/K(m)) = 0.1) within the N = 30 discretisation (the discrete Euler load
    is 0.09 % below pi^2), the end forces balance (no drag at rest), and during the hold the elastic
    energy never increases (the ends do no work)."""
    sc = Scene(bu=1.0, t_final=1.0, protocol="hold", protocol_time=0.05, runs=2, output_times=41)
    r = run(sc, device="cpu")
    assert np.all(r.status == 0)
    m = brentq(lambda m: 2 * (1 - ellipe(m) / ellipk(m)) - 0.1, 1e-9, 0.99)
    load = 4 * ellipk(m) ** 2
    f0x, fnx = r.forces[:, -1, 0], r.forces[:, -1, 2]
    np.testing.assert_allclose(f0x / load, 1 - 9.1e-4, atol=3e-4)
    np.testing.assert_allclose(f0x + fnx, 0.0, atol=1e-8 * load)
    e = elastic_energy(r.q)
    hold = r.tau >= 0.05
    assert np.all(np.diff(e[:, hold], axis=1) <= 1e-12 * e[:, hold][:, :-1])


def test_hold_until_the_end_reproduces_the_constant_drive_bitwise():
    """protocol = "hold" with protocol_time = 1 is the constant drive until the last step; the
    protocol tables (compiled in) give the same numbers as the constant kernel (compiled without)."""
    base = dict(bu=10.0, runs=3, output_times=11)
    c = run(Scene(**base), device="cpu")
    h = run(Scene(**base, protocol="hold", protocol_time=1.0), device="cpu")
    assert np.array_equal(c.q[:, :-1], h.q[:, :-1]) and np.array_equal(c.forces[:, :-1], h.forces[:, :-1])


@pytest.mark.parametrize("kw, match", [
    (dict(protocol="sine", protocol_time=0.1), "drive.protocol must be one of"),
    (dict(protocol="ramp"), "drive.protocol_time is required"),
    (dict(protocol_time=0.2), "only used by"),
    (dict(protocol="hold", protocol_time=1.5), "drive.protocol_time must be <= 1"),
    (dict(protocol="oscillate", protocol_time=0.3, t_final=0.95), "max D"),
])
def test_bad_protocol_settings_are_refused(kw, match):
    with pytest.raises(SceneError, match=match):
        Scene(bu=1.0, **kw)


def test_effects_registry_names_what_each_scene_compiles_in():
    """Each effect maps to one kernel switch; a scene compiles in exactly the effects it asks for."""
    from warp_filament.effects import EFFECTS, enabled, kernel_switches

    assert {e.switch for e in EFFECTS} == set(kernel_switches(Scene(bu=1.0)))
    assert enabled(Scene(bu=1.0, output_forces=False)) == []
    assert enabled(Scene(bu=1.0)) == ["contact forces"]
    assert enabled(Scene(bu=1.0, clamp=0.0, protocol="ramp", protocol_time=0.2)) == \
        ["clamp", "drive protocol", "contact forces"]


def test_force_output_compiled_out_leaves_the_motion_unchanged():
    """output.forces = false removes the rate solve from the record kernel: no forces (NaN), and
    the trajectory is bitwise the one computed with forces on."""
    on = run(Scene(bu=10.0, runs=2, output_times=11), device="cpu")
    off = run(Scene(bu=10.0, runs=2, output_times=11, output_forces=False), device="cpu")
    assert np.all(np.isfinite(on.forces)) and np.all(np.isnan(off.forces))
    assert np.array_equal(on.q, off.q)
