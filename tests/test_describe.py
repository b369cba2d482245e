"""Stores are self-describing: dimension scales, units, the scene as JSON, an xarray view, and
output.keep = "final"."""
import json

import h5py
import numpy as np
import pytest

from warp_filament import Scene, open_xarray
from warp_filament.api import run_to_store
from warp_filament.sweep import run_sweep, sweep_from_dict

BASE = dict(bu=20.0, n_segments=10, steps=200, growth_m=8, output_times=5)


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("describe")
    run_to_store(Scene(runs=3, **BASE), d / "all.h5", device="cpu")
    run_to_store(Scene(runs=3, output_keep="final", **BASE), d / "final.h5", device="cpu")
    spec = {"filament": {"n_segments": 10}, "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": 5},
            "sweep": {"runs_per_point": 2, "batch_runs": 3, "axes": {"bu": [5.0, 50.0], "a": [0.0, 0.5]}}}
    null = open("/dev/null", "w")
    sw = run_sweep(sweep_from_dict(spec), d / "sw", device="cpu", stream=null)
    spec["output"]["keep"] = "final"
    swf = run_sweep(sweep_from_dict(spec), d / "swf", device="cpu", stream=null)
    return d / "all.h5", d / "final.h5", sw, swf


def test_run_store_dimensions_units_and_scene(stores):
    with h5py.File(stores[0]) as f:
        assert [d.label for d in f["q"].dims] == ["run", "tau", "component"]
        assert [d.label for d in f["forces"].dims] == ["run", "tau", "force_component"]
        np.testing.assert_array_equal(f["q"].dims[1][0][()], f["tau"][()])
        assert [c.decode() for c in f["component"][:4]] == ["x_1", "y_1", "theta_1", "alpha_2"]
        assert f["forces"].attrs["units"] == "E_b / L^2" and "rad" in f["q"].attrs["units"]
        assert [d.label for d in f["features/crossings"].dims] == ["run"]
        assert Scene(**json.loads(f.attrs["scene_json"])) == Scene(runs=3, **BASE)


def test_sweep_store_has_the_axes_as_coordinates_of_point(stores):
    with h5py.File(stores[2]) as f:
        assert [d.label for d in f["q"].dims] == ["point", "run", "tau", "component"]
        names = sorted(s.name for s in f["q"].dims[0].values())
        assert names == ["/coords/a", "/coords/bu", "/point"]
        np.testing.assert_array_equal(np.stack([f["coords/bu"][()], f["coords/a"][()]], axis=1), f["points"][()])


def test_open_xarray_gives_labelled_variables(stores):
    pytest.importorskip("xarray")
    ds = open_xarray(stores[2])
    assert ds["q"].dims == ("point", "run", "tau", "component")
    assert list(ds["bu"].values) == [5.0, 5.0, 50.0, 50.0] and ds["bu"].dims == ("point",)
    assert ds["q"].attrs["units"].startswith("L")
    np.testing.assert_array_equal(ds["class"].values, h5py.File(stores[2])["class"][()])
    sel = ds["q"].sel(component="theta_1").isel(tau=-1)
    assert sel.shape == (4, 2)
    run = open_xarray(stores[0])
    assert run["q"].dims == ("run", "tau", "component") and run.sizes["run"] == 3


def test_keep_final_stores_the_last_record_and_the_same_classes(stores):
    with h5py.File(stores[0]) as a, h5py.File(stores[1]) as f:
        assert f["q"].shape == (3, 1, 12) and f["tau"][()].tolist() == [1.0]
        np.testing.assert_array_equal(f["q"][:, 0], a["q"][:, -1])
        np.testing.assert_array_equal(f["class"][()], a["class"][()])
    with h5py.File(stores[2]) as a, h5py.File(stores[3]) as f:
        assert f["q"].shape == (4, 2, 1, 12)
        np.testing.assert_array_equal(f["q"][:, :, 0], a["q"][:, :, -1])
        np.testing.assert_array_equal(f["class"][()], a["class"][()])


def test_nodes_follow_the_angle_records_and_the_drive(stores):
    """/nodes (run, tau, node, node_component) of a run store: links of length h = 1/N at the angles
    of /q, x_1 the stored x_1, and both ends where the drive puts them (a = 0, C = 0 here)."""
    with h5py.File(stores[0]) as f:
        x, q, t = f["nodes"][()], f["q"][()], f["t"][()]
        assert x.dtype == np.float64 and x.shape == (3, 5, 11, 2)
        assert [d.label for d in f["nodes"].dims] == ["run", "tau", "node", "node_component"]
        assert f["nodes"].attrs["units"] == "L" and [c.decode() for c in f["node_component"]] == ["x", "y"]
        np.testing.assert_array_equal(f["node"][()], np.arange(1, 12))
    link = np.diff(x, axis=2)
    np.testing.assert_allclose(np.linalg.norm(link, axis=-1), 0.1, rtol=0, atol=1e-14)
    theta = np.cumsum(q[..., 2:], axis=-1)
    np.testing.assert_allclose(np.angle(np.exp(1j * (np.arctan2(link[..., 1], link[..., 0]) - theta))), 0.0,
                               atol=1e-12)
    np.testing.assert_array_equal(x[:, :, 0], q[:, :, :2])
    bu = BASE["bu"]
    np.testing.assert_allclose(x[:, :, 0, 0] - x[:, :1, 0, 0], np.broadcast_to(bu * t, (3, 5)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x[:, :, -1, 0] - x[:, :1, -1, 0], -np.broadcast_to(bu * t, (3, 5)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x[:, :, [0, -1], 1] - x[:, :1, [0, -1], 1], 0.0, atol=1e-12)


def test_nodes_in_batch_and_merged_stores_are_the_run_stores_bits(stores):
    """The merged store carries /nodes, checksummed; point p, run j of the sweep holds the nodes a run
    store computes from the same records (keep = "final": the last record; the batch files then hold
    the last record and the settle state /settle_q, and no nodes: the merge computes them)."""
    from warp_filament.store import record_nodes, verify

    for merged, n_t in ((stores[2], 5), (stores[3], 1)):
        assert verify(merged) is None
        with h5py.File(merged) as f:
            x, q = f["nodes"][()], f["q"][()]
            assert x.shape == (4, 2, n_t, 11, 2) and "sha256" in f["nodes"].attrs
            assert [d.label for d in f["nodes"].dims] == ["point", "run", "tau", "node", "node_component"]
        np.testing.assert_array_equal(x, record_nodes(q))
        for b in sorted((merged.parent / "batches").glob("batch_*.h5")):
            with h5py.File(b) as h:
                assert "nodes" not in h and h["q"].shape[1] == (5 if n_t == 5 else 1) and "settle_q" in h
                np.testing.assert_array_equal(record_nodes(h["q"][()])[:, -n_t:], x[h["point"][()], h["run"][()]])
    with h5py.File(stores[2]) as a, h5py.File(stores[3]) as f:
        np.testing.assert_array_equal(f["nodes"][:, :, 0], a["nodes"][:, :, -1])
    with h5py.File(stores[0]) as a, h5py.File(stores[1]) as f:
        assert f["nodes"].shape == (3, 1, 11, 2)
        np.testing.assert_array_equal(f["nodes"][:, 0], a["nodes"][:, -1])


def test_open_xarray_has_the_nodes(stores):
    pytest.importorskip("xarray")
    ds = open_xarray(stores[2])
    assert ds["nodes"].dims == ("point", "run", "tau", "node", "node_component")
    assert list(ds["node_component"].values) == ["x", "y"] and ds["nodes"].attrs["units"] == "L"
    assert ds["nodes"].sel(node=1, node_component="x").shape == (4, 2, 5)
