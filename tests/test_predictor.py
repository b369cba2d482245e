"""The Newton predictor through order + predictor_extra history points (schemes.predictor) in the
2D global-memory kernels (CPU device): it moves a trajectory only within the Newton tolerance, and
a step whose Newton iteration fails from it is retried from the scheme's own predictor
(kernels.newton.advance); the on-chip kernel keeps the scheme's own."""
import numpy as np
import pytest

from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import Numerics, RunParams, split
from warp_filament.scene import Scene, SceneError, scene_from_dict

N = 10
BU, A, C = np.array([10.0, 30.0, 3.0]), np.array([0.3, 0.0, 1.0]), np.array([1.0, 100.0, 0.0])
# the drive stops at half the run ("hold"): the motion has a kink there, where an extrapolation
# through more points overshoots
HOLD = dict(steps=200, growth_m=16, times=5, protocol="hold", protocol_time=0.5, clamp_on=True)
KERNELS = {"separate passes": dict(variant="unfused"), "fused": dict(variant="global")}
ONCHIP = dict(variant="onchip")


def _start(runs=3):
    th = np.stack([np.cumsum(np.random.default_rng([1, i]).normal(0.0, 1e-7, N)) for i in range(runs)])
    return th, np.zeros((runs, 2))


def _run(**kw):
    th, x1 = _start()
    return simulate(th, x1, RunParams(BU, A, C, 0.5, 0.9 / BU), **split(**{**HOLD, **kw}), device="cpu")


@pytest.mark.parametrize("kernel", list(KERNELS))
def test_extended_predictor_stays_within_the_newton_tolerance(kernel):
    ref = _run(**KERNELS[kernel], predictor_extra=0)
    for extra in (1, 2):
        r = _run(**KERNELS[kernel], predictor_extra=extra)
        assert r.info["predictor_extra"] == extra
        assert np.all(r.status == 0) and np.all(ref.status == 0)
        d = max(float(np.abs(nodes(r.q[i]) - nodes(ref.q[i])).max()) for i in range(len(BU)))
        assert 0.0 < d < 1e-9          # other iterates (so the predictor is used), the same solution


@pytest.mark.parametrize("kernel", list(KERNELS))
def test_a_failed_try_from_the_extended_predictor_is_retried(kernel):
    """With max_newton = 5 every step converges from the scheme's predictor (X = 0), while from
    the one through 5 points the step at the kink does not: the kernel starts that step again from
    the scheme's predictor, and newton_max counts both tries (5 + 5).  The update test (accept on
    the last correction) fixes the counts; the default carried test may accept the retry's 5th
    iterate one earlier (measured 5 + 4)."""
    ref = _run(**KERNELS[kernel], predictor_extra=0, max_newton=5, newton_test="update")
    assert np.all(ref.status == 0) and ref.newton_max.max() <= 5
    r = _run(**KERNELS[kernel], predictor_extra=2, max_newton=5, newton_test="update")
    assert np.all(r.status == 0)
    assert r.newton_max.max() == 10                    # a retried step: 5 failed + 5
    # with too few iterations for either try the run is flagged (status 1), after both tries
    bad = _run(**KERNELS[kernel], predictor_extra=2, max_newton=4, newton_test="update")
    assert np.all(bad.status == 1) and np.all(bad.newton_max == 8)


def test_the_onchip_kernel_keeps_the_schemes_predictor():
    ref = _run(**ONCHIP, predictor_extra=0)
    r = _run(**ONCHIP, predictor_extra=2)
    assert r.info["variant"] == "onchip" and r.info["storage"] == "shared" and r.info["predictor_extra"] == 0
    np.testing.assert_array_equal(r.q, ref.q)
    # and it agrees with the global kernel that extrapolates through more points
    g = _run(variant="global", predictor_extra=2)
    assert g.info["variant"] == "global" and g.info["predictor_extra"] == 2
    assert float(np.abs(nodes(r.q[0]) - nodes(g.q[0])).max()) < 1e-9


def test_predictor_extra_is_checked():
    with pytest.raises(SceneError, match="integrator.predictor_extra"):
        Scene(bu=1.0, predictor_extra=4)               # bdf3 keeps 6 history points: at most 3 more
    with pytest.raises(SceneError, match="integrator.predictor_extra"):
        scene_from_dict({"drive": {"bu": 1.0}, "integrator": {"scheme": "bdf4", "predictor_extra": 3}})
    assert scene_from_dict({"drive": {"bu": 1.0}, "integrator": {"predictor_extra": 2}}).predictor_extra == 2
    with pytest.raises(SceneError, match="predictor_extra"):
        scene_from_dict({"drive": {"bu": 1.0}, "filament": {"dimension": 3}, "integrator": {"predictor_extra": 1}})
    th, x1 = _start(1)
    with pytest.raises(SceneError, match="integrator.predictor_extra"):
        simulate(th, x1, RunParams(10.0, 0.0, 0.0, 0.5, 0.09), numerics=Numerics(predictor_extra=-1), device="cpu")
