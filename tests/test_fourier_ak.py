"""The paper's curvature Fourier amplitudes a_k = |A_k| on shapes of known Fourier content, and the
Fig. 6 heatmap drawing them."""
import h5py
import numpy as np
import pytest

from warp_filament.fourier import curvature_amplitudes, curvature_coefficients, dft_amplitudes, sine_amplitudes

N = 30


def state(alpha, x1=(0.0, 0.0), theta1=0.0):
    """q = (x_1, y_1, theta_1, alpha_2..alpha_N) of a filament with joint angles ``alpha``."""
    return np.concatenate([np.asarray(x1, float), [theta1], np.asarray(alpha, float)])


def test_ak_of_a_shape_with_known_fourier_content():
    """alpha_j = c0 + c1 cos(2 pi m j' / (N-1) + phi) + c2 sin(2 pi p j' / (N-1)), j' = j - 2:
    A_1 = (N-1) c0, A_{m+1} = (N-1) c1 e^{i phi} / 2, |A_{p+1}| = (N-1) c2 / 2, every other a_k
    (k <= N/2) zero; a rigid motion (x_1, theta_1) changes nothing."""
    c0, c1, c2, m, p, phi = 0.02, 0.1, 0.04, 2, 5, 0.7
    j = np.arange(N - 1)
    alpha = c0 + c1 * np.cos(2 * np.pi * m * j / (N - 1) + phi) + c2 * np.sin(2 * np.pi * p * j / (N - 1))
    q = state(alpha, x1=(0.3, -0.2), theta1=1.1)
    a = curvature_amplitudes(q, kmax=20)
    assert a.shape == (20,)
    want = np.zeros(20)
    want[0], want[m], want[p] = (N - 1) * c0, (N - 1) * c1 / 2, (N - 1) * c2 / 2   # a_1, a_{m+1}, a_{p+1}
    np.testing.assert_allclose(a, want, atol=1e-13)
    A = curvature_coefficients(q)
    assert A[m] == pytest.approx((N - 1) * c1 / 2 * np.exp(1j * phi), abs=1e-13)
    np.testing.assert_allclose(curvature_amplitudes(state(alpha), kmax=20), a, atol=1e-14)
    np.testing.assert_allclose(curvature_amplitudes(q, kmax=None), dft_amplitudes(q), atol=0)
    # mirror: a_k = a_{N+1-k} for k >= 2 (so k = 20 at N = 30 is k = 11's mirror)
    full = curvature_amplitudes(q, kmax=None)
    np.testing.assert_allclose(full[1:], full[1:][::-1], atol=1e-13)


def test_a1_is_the_total_turning_and_an_arc_has_no_other_mode():
    """A circular arc (all joints alpha = c) turning by (N-1) c: a_1 = (N-1) c = |theta_N - theta_1|,
    a_k = 0 for k >= 2; its sine projection, by contrast, spreads over the odd modes."""
    c = np.pi / (N - 1)                                  # a U-shape turning by pi
    a = curvature_amplitudes(state(np.full(N - 1, c)), kmax=20)
    assert a[0] == pytest.approx(np.pi, rel=1e-13)
    assert np.max(a[1:]) < 1e-13
    b = sine_amplitudes(state(np.full(N - 1, c)), kmax=4)
    assert abs(b[0]) > 0.5 and abs(b[2]) > 0.1 and abs(b[1]) < 1e-12


def test_ak_batched_shapes():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(3, 7, N + 2))
    a = curvature_amplitudes(q, kmax=12)
    assert a.shape == (3, 7, 12)
    np.testing.assert_allclose(a[1, 4], curvature_amplitudes(q[1, 4], kmax=12), rtol=1e-14)


def _tiny_store(path, bu=50.0):
    """A run store with just what ``plots.modes`` reads: t, q (1 run, 40 records) and /scene bu."""
    t = np.concatenate([[0.0], np.geomspace(1e-6, 1e-2, 39)])
    j = np.arange(N - 1)
    amp = np.exp(-((np.log(t[:, None] + 1e-12) + 9) ** 2) / 4)           # a bump in time
    alpha = 1e-3 * amp * np.cos(2 * np.pi * 3 * j / (N - 1))[None, :]
    q = np.concatenate([np.zeros((40, 3)), alpha], axis=1)[None]
    with h5py.File(path, "w") as f:
        f["t"], f["q"] = t, q
        f.create_group("scene").attrs["bu"] = bu
    return path


@pytest.mark.parametrize("amplitude", ["dft", "sine"])
def test_modes_heatmap_draws_ak_with_a_colour_bar(tmp_path, amplitude):
    from warp_filament import plots

    store = _tiny_store(tmp_path / "s.h5")
    out = tmp_path / "m.png"
    plots.modes(store, out, amplitude=amplitude)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    assert plots._store_label(store) == "Bu = 50"
    with pytest.raises(ValueError, match="amplitude"):
        plots.modes(store, out, amplitude="bogus")
