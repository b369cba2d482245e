"""Every plot renders a non-empty PNG from real (small) stores; wrong store kinds get clear errors."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from warp_filament import Scene
from warp_filament.api import run_to_store
from warp_filament.plots import KINDS, plot
from warp_filament.sweep import run_sweep, sweep_from_dict


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("plots")
    run_to_store(Scene(bu=20.0, n_segments=10, runs=3, steps=200, growth_m=8, output_times=21,
                       output_log_times=40), d / "run.h5", device="cpu")
    sw = sweep_from_dict({"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8},
                          "output": {"times": 5},
                          "sweep": {"runs_per_point": 3, "axes": {"bu": {"log": [5.0, 500.0, 3]}}}})
    sw2 = sweep_from_dict({"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8},
                           "output": {"times": 5},
                           "sweep": {"runs_per_point": 3, "axes": {"bu": {"log": [5.0, 500.0, 3]},
                                                                   "a": {"lin": [0.0, 1.0, 2]}}}})
    null = open("/dev/null", "w")
    return (d / "run.h5", run_sweep(sw, d / "sw", device="cpu", stream=null),
            run_sweep(sw2, d / "sw2", device="cpu", stream=null))


def noise_map_json(sweep_store, tmp_path):
    """A (Bu, noise) map file in studies/noise_map.py's format from the sweep store's classes, its
    points taken as two noise variances."""
    from warp_filament.classify import CLASS_NAMES
    from warp_filament.stats import class_frequencies

    with h5py.File(sweep_store) as f:
        bu, cls = f["points"][:, 0], f["class"][()]
    rows = []
    for v in (1e-14, 1e-10):
        fr = class_frequencies(cls)
        for i, b in enumerate(bu):
            rows.append({"bu": float(b), "noise_variance": v, "runs": int(cls.shape[1]),
                         "counts": {c: int(fr.counts[i, j]) for j, c in enumerate(CLASS_NAMES)},
                         **{f"{c}_ci95": [float(fr.low[i, j]), float(fr.high[i, j])]
                            for j, c in enumerate(CLASS_NAMES[:3])}})
    path = tmp_path / "noise_map.json"
    path.write_text(json.dumps({"rows": rows}))
    return path


@pytest.mark.parametrize("kind", KINDS)
def test_plot_renders(stores, kind, tmp_path):
    run_store, sweep_store, map_store = stores
    store = {"classes": sweep_store, "forcemap": sweep_store, "regions": map_store,
             "noisemap": noise_map_json(sweep_store, tmp_path)}.get(kind, run_store)
    out = tmp_path / f"{kind}.png"
    plot(kind, store, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000


@pytest.mark.parametrize("kind, point", [("shapes", None), ("shapes", 2), ("fourier", 1), ("fourier3d", 0),
                                         ("modes", 0)])
def test_run_plots_take_a_sweep_point(stores, kind, point, tmp_path):
    out = tmp_path / f"{kind}.png"
    plot(kind, stores[1], out, point=point)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    with pytest.raises(ValueError, match="points 0..2"):
        plot(kind, stores[1], out, point=3)


def test_region_labels_name_the_coexisting_classes():
    from warp_filament.plots import region_labels

    names = ("flip", "loop", "knot", "unsettled")
    fr = [[1.0, 0.0, 0.0, np.nan], [0.5, 0.5, 0.0, np.nan], [0.0, 0.99, 0.01, np.nan], [0.0, 0.6, 0.4, np.nan]]
    assert region_labels(np.array(fr), names).tolist() == ["flip", "flip+loop", "loop", "loop+knot"]
    assert region_labels(np.array(fr), names, unsettled=[0.0, 0.6, 0.5, 0.0]).tolist() == \
        ["flip", "mostly unsettled", "loop", "loop+knot"]


def test_region_map_refuses_a_one_axis_sweep(stores, tmp_path):
    with pytest.raises(ValueError, match="exactly"):
        plot("regions", stores[1], tmp_path / "r.png")


def test_plot_cli_rejects_wrong_store(stores, tmp_path):
    run_store, sweep_store, _ = stores
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "plot", "fourier", str(sweep_store),
                        "--out", str(tmp_path / "x.png")], capture_output=True, text=True)
    assert p.returncode == 2 and "sweep store" in p.stderr


def test_plots_leave_the_backend_and_pyplot_alone(stores, tmp_path):
    """A notebook user's backend is not switched and pyplot is not imported by a plot."""
    code = ("import sys, matplotlib; matplotlib.use('pdf'); from warp_filament.plots import plot; "
            f"plot('shapes', {str(stores[0])!r}, {str(tmp_path / 'x.png')!r}); "
            "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[-2:] == ["pdf", "False"], p.stdout
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_noisemap_cli_takes_the_map_file(stores, tmp_path):
    path = noise_map_json(stores[1], tmp_path)
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "plot", "noisemap", str(path),
                        "--out", str(tmp_path / "m.png")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


WRONG = {"shapes": "3d", "fourier": "sweep", "fourier3d": "sweep", "modes": "sweep", "forces": "sweep",
         "peaks": "sweep", "movie": "sweep", "classes": "run", "regions": "run", "forcemap": "run"}


@pytest.mark.parametrize("kind", sorted(WRONG))
def test_every_plot_refuses_the_wrong_store_kind_in_one_line(stores, kind, tmp_path, capsys):
    from warp_filament.cli import main

    if WRONG[kind] == "3d":                    # a store without /q stands for a 3D one
        store = tmp_path / "no_q.h5"
        with h5py.File(store, "w") as f:
            f["nodes"] = np.zeros((1, 2, 3, 3))
            f["tau"] = np.linspace(0, 1, 2)
    else:
        store = {"run": stores[0], "sweep": stores[1]}[WRONG[kind]]
    out = tmp_path / ("m.gif" if kind == "movie" else "x.png")
    assert main(["plot", kind, str(store), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(store) in err and f"plot {kind}" in err
    assert not out.exists()


def test_sparse_sweep_classes_are_markers_not_lines(stores, tmp_path):
    from matplotlib.lines import Line2D

    from warp_filament.plots import classes

    fig = classes(stores[1], tmp_path / "c.png")            # 3 points: sparse
    ax = fig.axes[0]
    drawn = [ln for ln in ax.get_children() if isinstance(ln, Line2D) and len(ln.get_xdata()) > 1]
    assert all(ln.get_linestyle() == "None" for ln in drawn)         # nothing joins the points
    assert sum(ln.get_marker() == "o" for ln in drawn) == 4            # one marker series per class
    assert ax.get_xlabel() == "Bu" and "fraction" in ax.get_ylabel()


def test_axes_name_quantity_and_unit(stores, tmp_path):
    from warp_filament.plots import forces, modes

    fig = forces(stores[0], tmp_path / "f.png")
    assert "E_b / L^2" in fig.axes[0].get_ylabel() and "L^4 / E_b" in fig.axes[0].get_xlabel()
    assert fig.axes[0].get_legend().get_texts()[0].get_text().startswith("run 0: ")
    fig = forces(stores[1], tmp_path / "f.png", point=1)
    assert fig.axes[0].get_xlabel() == "t / t_final"
    assert modes(stores[1], tmp_path / "m.png", point=0).axes[0].get_xlabel() == "t / t_final"


@pytest.mark.parametrize("where", ["run", "point"])
def test_movie_has_one_frame_per_record(stores, where, tmp_path):
    from PIL import Image

    from warp_filament.cli import main

    store, extra = (stores[0], ["--run", "2"]) if where == "run" else (stores[1], ["--point", "1", "--run", "1"])
    out = tmp_path / "m.gif"
    assert main(["plot", "movie", str(store), "--out", str(out), *extra]) == 0
    with h5py.File(store) as f:
        records = f["tau"].shape[0]
    with Image.open(out) as im:
        assert im.n_frames == records > 1
