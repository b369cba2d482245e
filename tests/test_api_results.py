"""The Python API returns what the CLI stores: ``warp_filament.run`` gives the classes and features
of the store's /class and /features/*; ``to_dataframe`` a per-run table of a store or a result."""
import h5py
import numpy as np
import pytest

import warp_filament
from warp_filament import Scene, run, run_to_store, to_dataframe
from warp_filament.classify import CLASS_NAMES
from warp_filament.sweep import run_sweep, sweep_from_dict
from warp_filament.tables import per_run_columns

SCENE = dict(bu=50.0, n_segments=12, runs=4, output_times=11)


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    d = tmp_path_factory.mktemp("api")
    result = run(Scene(**SCENE), device="cpu")
    run_to_store(Scene(**SCENE), d / "run.h5", device="cpu")
    sw = sweep_from_dict({"filament": {"n_segments": 12}, "integrator": {"uniform_steps": 200, "growth_m": 8},
                          "output": {"times": 5}, "sweep": {"runs_per_point": 3, "axes": {"bu": [5.0, 50.0]}}})
    return result, d / "run.h5", run_sweep(sw, d / "sw", device="cpu", stream=open("/dev/null", "w"))


def test_run_returns_the_stored_classes_and_features(made):
    result, store, _ = made
    with h5py.File(store) as f:
        cls = f["class"][()]
        feats = {k: v[()] for k, v in f["features"].items()}
    np.testing.assert_array_equal(result.classes, cls)
    assert list(result.class_names) == [CLASS_NAMES[c] for c in cls]
    assert set(result.features) == set(feats) and feats
    for k, v in feats.items():
        np.testing.assert_array_equal(result.features[k], v)
    assert "loop" in result.class_names                     # Bu 50: loops


def test_to_dataframe_of_a_run_store_and_of_a_result_agree(made):
    result, store, _ = made
    df = to_dataframe(store)
    assert len(df) == SCENE["runs"] and list(df["run"]) == list(range(SCENE["runs"]))
    assert list(df["class"].cat.categories) == list(CLASS_NAMES)
    with h5py.File(store) as f:
        assert list(df["class"]) == [CLASS_NAMES[c] for c in f["class"][()]]
        np.testing.assert_array_equal(df["crossings"], f["features/crossings"][()])
    dr = to_dataframe(result)
    assert list(dr.columns) == list(df.columns)
    assert list(dr["class"]) == list(df["class"])


def test_to_dataframe_of_a_sweep_has_one_row_per_run_with_its_point(made):
    _, _, sweep = made
    df = to_dataframe(sweep)
    with h5py.File(sweep) as f:
        cls, pts = f["class"][()], f["points"][:, 0]
    assert len(df) == cls.size and list(df.columns[:3]) == ["point", "bu", "run"]
    for (p, r), row in df.set_index(["point", "run"]).iterrows():
        assert row["bu"] == pts[p] and row["class"] == CLASS_NAMES[cls[p, r]]
    cols = per_run_columns(sweep)
    np.testing.assert_array_equal(cols["class"], cls.ravel())
    assert warp_filament.to_dataframe is to_dataframe
