"""``open_xarray``: lazy (dask arrays over the open file) where dask is installed, eager on request;
classes as named categories (``class_name``, CF flag attributes on ``class``)."""
import h5py
import numpy as np
import pytest

from warp_filament import open_xarray
from warp_filament.classify import CLASS_NAMES
from warp_filament.sweep import run_sweep, sweep_from_dict

xr = pytest.importorskip("xarray")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    sw = sweep_from_dict({"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8},
                          "output": {"times": 5}, "sweep": {"runs_per_point": 3, "axes": {"bu": [5.0, 50.0]}}})
    return run_sweep(sw, tmp_path_factory.mktemp("xr") / "sw", device="cpu", stream=open("/dev/null", "w"))


def test_lazy_dataset_reads_on_compute_and_closes(store):
    da = pytest.importorskip("dask.array")
    ds = open_xarray(store)
    assert isinstance(ds["q"].data, da.Array) and isinstance(ds["nodes"].data, da.Array)
    with h5py.File(store) as f:
        q, cls = f["q"][()], f["class"][()]
    np.testing.assert_array_equal(ds["q"].values, q)
    assert ds["q"].isel(tau=-1).sel(component="theta_1").shape == (2, 3)
    ds.close()
    with pytest.raises(Exception):
        ds["q"].values                                  # the file is closed: nothing left to read
    with open_xarray(store) as again:
        np.testing.assert_array_equal(again["class"].values, cls)


def test_eager_dataset_and_named_classes(store):
    ds = open_xarray(store, lazy=False)
    assert isinstance(ds["q"].data, np.ndarray)
    with h5py.File(store) as f:
        cls = f["class"][()]
    assert ds["class_name"].dims == ("point", "run")
    assert ds["class_name"].values.tolist() == [[CLASS_NAMES[c] for c in row] for row in cls]
    assert ds["class"].attrs["flag_meanings"].split() == list(CLASS_NAMES)
    assert ds["class"].attrs["flag_values"].tolist() == [0, 1, 2, 3]
    assert ds.attrs["warp_filament_version"] and ds["bu"].values.tolist() == [5.0, 50.0]
