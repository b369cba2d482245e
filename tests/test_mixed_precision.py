"""precision = "mixed": float64 through the singular start, float32 after (engine.simulate)."""
import numpy as np
import pytest

from conftest import noise_state
from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import Numerics, RunParams, SaveAt

NUM = dict(steps=300, growth_m=8)
KW = dict(save=SaveAt(times=11), device="cpu")


@pytest.fixture(scope="module")
def runs():
    th, x1 = noise_state(n=8, seed=3)
    th, x1 = np.repeat(th, 3, axis=0) * np.array([[1.0], [0.7], [1.3]]), np.zeros((3, 2))
    args = (th, x1, RunParams(10.0, 0.0, 0.0, 0.5, 0.09))
    return (simulate(*args, numerics=Numerics(precision="float64", **NUM), **KW),
            simulate(*args, numerics=Numerics(precision="mixed", mixed_switch=0.35, **NUM), **KW),
            simulate(*args, numerics=Numerics(precision="float32", **NUM), **KW))


def test_mixed_runs_where_float32_cannot_start(runs):
    r64, rm, r32 = runs
    assert np.all(r32.status == 3)                      # float32 alone: singular at the paper's noise
    assert np.all(rm.status == 0) and np.all(r64.status == 0)
    assert rm.info["mixed_switch_tau"] >= 0.35 and rm.info["precision"] == "mixed"


def test_mixed_is_float64_before_the_switch_and_close_after(runs):
    r64, rm, _ = runs
    before = r64.tau < rm.info["mixed_switch_tau"]
    assert before.sum() == 4                            # records at tau = 0, 0.1, 0.2, 0.3
    np.testing.assert_array_equal(rm.q[:, before], r64.q[:, before])
    np.testing.assert_array_equal(rm.forces[:, before], r64.forces[:, before])
    d = np.abs(nodes(rm.q[:, -1]) - nodes(r64.q[:, -1])).max()
    assert 0.0 < d < 1e-3, d                            # float32 after the switch: close, not equal
