"""Free ends, background flow and thermal noise (effects drive.ends = "free", [flow], [thermal]).

Physics checks: a straight rod in a linear flow rotates and translates as a material line (RFT:
theta' = n.G t exactly, centre velocity u(x_c)), converging at the scheme's order; with Brownian
forces a free filament's bending modes reach equipartition, <(c.alpha)^2> = kT h for any unit
vector c of joint angles (the energy sum alpha_i^2 / 2h is diagonal), for the slow modes that the
implicit Euler step resolves."""
import numpy as np
import pytest

from warp_filament import Scene, run
from warp_filament.api import noise_seeds
from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import Numerics, Physics, RunParams, SaveAt
from warp_filament.scene import SceneError

N, TH0 = 30, 0.3


def rod(flow, steps, growth_m):
    th, x1 = np.full((1, N), TH0), np.zeros((1, 2))
    return simulate(th, x1, RunParams(0.0, 0.0, 0.0, 0.5, 1.0), numerics=Numerics(steps=steps, first_step=1e-6,
                    growth_m=growth_m), physics=Physics(ends="free", flow=flow), save=SaveAt(times=11), device="cpu")


@pytest.mark.parametrize("name, flow, angle, centre", [
    ("shear", ((0.0, 1.0), (0.0, 0.0)), lambda t: np.arctan2(1.0, 1.0 / np.tan(TH0) + t),
     lambda c0, t: np.stack([c0[0] + c0[1] * t, c0[1] + 0 * t], -1)),
    ("extension", ((1.0, 0.0), (0.0, -1.0)), lambda t: np.arctan(np.tan(TH0) * np.exp(-2 * t)),
     lambda c0, t: np.stack([c0[0] * np.exp(t), c0[1] * np.exp(-t)], -1)),
])
def test_rigid_rod_rotates_and_translates_with_the_flow(name, flow, angle, centre):
    errs = []
    for steps, m in ((200, 8), (400, 16)):            # halve the step and the start ratio - 1
        r = rod(flow, steps, m)
        assert r.status[0] == 0
        th = np.cumsum(r.q[0, :, 2:], axis=-1)
        assert np.abs(th - th[:, :1]).max() < 1e-12                  # stays straight
        x = nodes(r.q[0])
        c = x.mean(axis=1)
        np.testing.assert_allclose(c, centre(c[0], r.t[0]), atol=1e-5)
        np.testing.assert_allclose(r.forces[0, :, :2], 0.0, atol=1e-12)   # force-free
        errs.append(np.abs(th[:, 0] - angle(r.t[0])).max())
    assert errs[1] < 1e-5 and errs[0] / errs[1] > 2 ** 2.5           # third order (bdf3)


def test_equipartition_of_the_slow_bending_modes():
    """512 free filaments, kT = 1e-3, from straight, t = 0.01 (5 relaxation times of the slowest
    bending mode), dt = 4e-6: <(c_k.alpha)^2> / (kT h) for the normalised sine vectors c_k,
    k = 1..3, pooled, is 1 within 4 standard errors.  Faster modes are damped by the implicit
    Euler step (variance ratio 1 / (1 + lambda dt / 2)): mode 10 stays clearly below 1."""
    runs, kt, h = 512, 1e-3, 1.0 / N
    sc = Scene(bu=0.0, ends="free", t_final=0.01, kt=kt, scheme="bdf1", noise_variance=0.0, runs=runs,
               steps=2500, output_times=11)
    r = run(sc, device="cpu")
    assert np.all(r.status == 0)
    al = r.q[:, -1, 3:]
    s = np.arange(1, N) / N
    ratio = []
    for k in (1, 2, 3, 10):
        c = np.sin(k * np.pi * s)
        c /= np.linalg.norm(c)
        ratio.append(np.mean((al @ c) ** 2) / (kt * h))
    pooled = np.mean(ratio[:3])
    se = np.sqrt(2.0 / (3 * runs))
    assert abs(pooled - 1.0) < 4 * se, ratio
    assert ratio[3] < 0.8, ratio


def test_thermal_noise_is_reproducible_and_independent_of_the_batch():
    sc = Scene(bu=0.0, ends="free", t_final=0.001, kt=1e-3, scheme="bdf1", noise_variance=0.0, runs=4,
               steps=200, output_times=3)
    a, b = run(sc, device="cpu"), run(sc, device="cpu")
    assert np.array_equal(a.q, b.q) and np.all(a.status == 0)
    assert np.abs(a.q[:, -1, 3:]).max() > 0                          # the noise did something
    # run 2 alone (same seed as run 2 of the batch) gives the same trajectory
    th, x1 = np.zeros((1, N)), np.zeros((1, 2))
    alone = simulate(th, x1, RunParams(0.0, 0.0, 0.0, 0.5, 0.001, seeds=noise_seeds(sc, [2])),
                     numerics=Numerics(scheme="bdf1", steps=200, first_step=0.5 / 200),
                     physics=Physics(ends="free", kt=1e-3), save=SaveAt(times=3), device="cpu")
    assert np.array_equal(alone.q[0], a.q[2])


@pytest.mark.parametrize("kw, match", [
    (dict(bu=1.0, ends="free", t_final=0.1), "drive.bu must be 0"),
    (dict(bu=0.0, ends="free"), "t_final is required"),
    (dict(bu=1.0, kt=1e-3), "bdf1"),
    (dict(bu=1.0, kt=-1.0, scheme="bdf1"), "thermal.kt must be > 0"),
    (dict(bu=1.0, shear=1.0, solver="dense"), "solver = 'chain'"),
    (dict(bu=1.0, ends="loose"), "drive.ends must be"),
])
def test_bad_free_flow_thermal_settings_are_refused(kw, match):
    with pytest.raises(SceneError, match=match):
        Scene(**kw)
