"""The paper's figures as drawn (Fig. 4 snapshots with the Fourier column, Fig. 6 peak-time collapse,
Fig. 7 trajectories) and the helpers behind them, on constructed data and small CPU stores."""
import h5py
import numpy as np
import pytest

from warp_filament import plots
from warp_filament.fourier import collapse_ordinate, fit_peak_law, mean_peak_times
from warp_filament.sweep import run_sweep, sweep_from_dict

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper_figs")
    sw = sweep_from_dict({"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8},
                          "output": {"times": 6},
                          "sweep": {"runs_per_point": 3, "axes": {"bu": [2.0, 50.0]}}})
    return run_sweep(sw, d / "sw", device="cpu", stream=open("/dev/null", "w"))


def _fake_classes(path, classes):
    with h5py.File(path, "r+") as f:
        f["class"][...] = np.asarray(classes)


def test_fig4_panels_rows_and_common_scale(sweep_store, tmp_path):
    out = tmp_path / "fig4.png"
    rows = [(0, 0), (1, 2)]
    fig = plots.shapes(sweep_store, out, rows=rows, snapshots=5)
    assert out.read_bytes()[:8] == PNG
    # 2 rows x (5 snapshots + 1 Fourier column) + the colour bar
    assert len(fig.axes) == 2 * (5 + 1) + 1
    shape_axes = [ax for ax in fig.axes[:-1] if ax.get_title() != "Fourier plane" and not ax.get_xlabel()
                  and "a_2" not in ax.get_ylabel()]
    lims = {(ax.get_xlim(), ax.get_ylim()) for ax in shape_axes}
    assert len(lims) == 1                                    # one scale for every shape panel
    labels = [fig.axes[r * 6].get_ylabel() for r in range(2)]
    assert labels[0].startswith("Bu = 2\nrun 0") and labels[1].startswith("Bu = 50\nrun 2")
    with pytest.raises(ValueError, match="runs 0..2"):
        plots.shapes(sweep_store, out, rows=[(0, 3)])


def test_fig4_default_rows_add_the_other_classes(sweep_store, tmp_path):
    with h5py.File(sweep_store) as f:
        old = f["class"][()]
    try:
        _fake_classes(sweep_store, [[0, 0, 1], [1, 2, 2]])
        assert plots.shape_rows(sweep_store) == [(0, 0), (0, 2), (1, 0), (1, 1)]
        fig = plots.shapes(sweep_store, tmp_path / "x.png", snapshots=4, fourier_column=False)
        assert len(fig.axes) == 4 * 4
    finally:
        _fake_classes(sweep_store, old)


def test_collapse_recovers_beta_of_an_exponential_peak_law():
    """Modes a_k(t) = exp(-(ln t - ln T_k)^2) peak at T_k = T0 exp(-beta k^(1/4)) exactly on the
    record grid: mean_peak_times finds the T_k and the fit recovers beta and T0."""
    beta, t0 = 8.4, 6.2
    k = np.arange(1, 16)
    tk = t0 * np.exp(-beta * k ** 0.25)
    t = np.sort(np.concatenate([np.geomspace(1e-9, 1.0, 3000), tk]))
    amp = np.exp(-(np.log(t)[:, None] - np.log(tk)[None, :]) ** 2)       # (n_times, K)
    from warp_filament.fourier import peak_times
    found = peak_times(t, amp)
    np.testing.assert_allclose(found, tk, rtol=1e-12)
    fit = fit_peak_law(k[3:12], found[3:12])
    assert abs(fit.beta - beta) < 1e-9 and abs(fit.T0 - t0) < 1e-8
    y = collapse_ordinate(found)
    np.testing.assert_allclose(y, (beta * k ** 0.25 - np.log(t0)) ** 4, rtol=1e-10)


def test_mean_peak_times_of_constructed_states():
    """States whose joint angles are one cosine of frequency m growing then decaying with a peak at
    T_m: the DFT amplitude a_{m+1} peaks at T_m; sine mode gives one peak time per k as well."""
    n = 30
    t = np.geomspace(1e-6, 1.0, 400)
    j = np.arange(n - 1)
    q = np.zeros((2, t.size, n + 2))
    for m, tm in ((3, 1e-3), (6, 1e-5)):
        env = np.exp(-(np.log(t) - np.log(tm)) ** 2)
        q[:, :, 3:] += env[None, :, None] * 0.01 * np.cos(2 * np.pi * m * j / (n - 1))[None, None, :]
    k, tk = mean_peak_times(t, q, 20)
    assert k[0] == 1 and k.size == 20
    i3, i6 = (np.argmin(np.abs(np.log(t / tm))) for tm in (1e-3, 1e-5))
    assert tk[3] == t[i3] and tk[6] == t[i6]                     # a_4 = |A_4| is frequency 3
    ks, ts = mean_peak_times(t, q, 10, mode="sine")
    assert ts.shape == (10,)
    with pytest.raises(ValueError, match="mode"):
        mean_peak_times(t, q, 10, mode="cosine")


def test_peak_collapse_draws_several_stores(tmp_path):
    from warp_filament import Scene
    from warp_filament.api import run_to_store

    paths = []
    for bu in (2.0, 20.0):
        p = tmp_path / f"bu{bu:g}.h5"
        run_to_store(Scene(bu=bu, n_segments=10, runs=2, steps=200, growth_m=8, output_times=11,
                           output_log_times=60), p, device="cpu")
        paths.append(p)
    out = tmp_path / "collapse.png"
    fits = plots.peak_collapse(paths, out)
    assert out.read_bytes()[:8] == PNG
    assert set(fits) == {str(p) for p in paths}
    for p in paths:
        f = fits[str(p)]
        assert np.isfinite(f.beta) and f.n == 6            # N = 10: a_1..a_9, fitted k = 4..9
        k, tk, tf = plots.store_peak_times(p)
        kn, tkn, _ = plots.store_peak_times(p, normalise=True)
        np.testing.assert_allclose(tkn, tk / tf)
        assert abs(plots.store_peak_fit(p, normalise=True).beta - f.beta) < 1e-9   # t / t_final: same beta


def test_fourier_plot_overlays_and_titles(sweep_store, tmp_path):
    out = tmp_path / "f7.png"
    fig = plots.fourier(sweep_store, out, point=1)
    assert out.read_bytes()[:8] == PNG
    ax = fig.axes[0]
    assert ax.get_title().startswith("Bu = 50, 3 runs")
    assert len(ax.collections) >= 3                      # one time-coloured line per run
    leg = ax.get_legend()
    assert leg is not None and all("t / t_final" in t.get_text() for t in leg.get_texts())


def test_fig6_modes_has_the_early_snapshot_row(sweep_store, tmp_path):
    from warp_filament import Scene
    from warp_filament.api import run_to_store

    p = tmp_path / "run.h5"
    run_to_store(Scene(bu=20.0, n_segments=10, runs=1, steps=200, growth_m=8, output_times=11,
                       output_log_times=40), p, device="cpu")
    fig = plots.modes(p, tmp_path / "m.png", snapshots=6)
    assert len(fig.axes) == 2 + 2 + 6                  # two heatmaps, their colour bars, six shapes
    assert [ax.get_title().startswith("t = ") for ax in fig.axes[4:]] == [True] * 6
    times = [float(ax.get_title()[4:]) for ax in fig.axes[4:]]
    assert times == sorted(times) and times[0] > 0
    assert len(plots.modes(p, tmp_path / "m0.png", snapshots=0).axes) == 4
    fig = plots.modes(sweep_store, tmp_path / "mp.png", point=1)
    assert fig.axes[0].get_xlabel() == "t / t_final"


def _knot_onset():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "studies" / "knot_onset.py"
    spec = importlib.util.spec_from_file_location("knot_onset", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_knot_onset_reclassifies_with_thresholds_as_keywords():
    """The study's variants come from the classify functions' keywords: the defaults reproduce
    classify(), the module constants are left as they were."""
    from warp_filament import Scene, run
    from warp_filament import classify as cl

    ko = _knot_onset()
    before = (cl.SETTLE_TOL, cl.U_RATIO, cl.FOURIER_KNOT_A1)
    r = run(Scene(bu=20.0, n_segments=10, runs=3, steps=300, growth_m=8, output_times=31), device="cpu")
    tau, q, st = np.asarray(r.tau), np.asarray(r.q), np.asarray(r.status)
    v = ko.variants(tau, q, st)
    assert (cl.SETTLE_TOL, cl.U_RATIO, cl.FOURIER_KNOT_A1) == before
    np.testing.assert_array_equal(v["u_ratio=0.5"], cl.classify(tau, q, st)[0])
    np.testing.assert_array_equal(v["settle_tol=3"], v["u_ratio=0.5"])
    np.testing.assert_array_equal(v[f"fourier knot_a1={np.pi / 4:.3g}"], cl.fourier_class(q[:, -1]))
    assert {f"window={tau[-1] - tau[-1 - w]:.2g}" for w in ko.WINDOWS} <= set(v)


def test_knot_onset_summary_and_tables_of_constructed_rows():
    ko = _knot_onset()
    rows = []
    for bu, (fl, lo, kn) in {1.0: (90, 10, 0), 2.0: (0, 100, 0), 100.0: (0, 99, 1), 1000.0: (0, 80, 20)}.items():
        cls = np.array([0] * fl + [1] * lo + [2] * kn)
        rows.append(ko.row_of(0.5, bu, "u_ratio=0.5", cls))
    s = ko.summary(rows)[0.5]
    assert s["loops_appear"] == 1.0 and s["flips_disappear"] == 1.0
    assert s["knots_appear"] == 1000.0 and s["knots_frequent"] == 1000.0      # 1 % at 100 is below 2 %
    text = ko.tables(rows)
    assert "| 1000 | 20 [" in text and "| 0.5 | 90/10 | 0/100 |" in text


def test_fourier3d_has_time_colour_bar_and_class_title(sweep_store, tmp_path):
    fig = plots.fourier3d(sweep_store, tmp_path / "f3.png", point=0)
    assert (tmp_path / "f3.png").read_bytes()[:8] == PNG
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "t / t_final"
    assert fig.axes[0].get_title().startswith("Bu = 2, 3 runs")
