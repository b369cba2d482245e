import numpy as np
import pytest
import warp as wp

wp.config.quiet = True
wp.init()

# a small scene file (TOML text) for command-line tests: 2 runs, N = 10, 200 uniform steps, 5 records
TOY_SCENE = """[filament]
n_segments = 10
[drive]
bu = 20.0
[ensemble]
runs = 2
[integrator]
uniform_steps = 200
growth_m = 8
[output]
times = 5
"""

DEVICES = ["cpu"] + (["cuda"] if wp.is_cuda_available() else [])


@pytest.fixture(params=DEVICES)
def device(request):
    """Every engine test runs on every available Warp device."""
    return request.param


def noise_state(n=30, seed=1, var=1e-14):
    """(theta0 (1, n), x1 (1, 2)): the paper's noise on (theta_1, alpha_2..alpha_N)."""
    q = np.random.default_rng(seed).normal(0.0, np.sqrt(var), n)
    return np.cumsum(q)[None, :], np.zeros((1, 2))
