"""3D scenes: the keys and their validation, initial states, the CLI run and its store."""
import os

import h5py
import numpy as np
import pytest

from warp_filament import api
from warp_filament.options import RunParams, split
from warp_filament.cli import main
from warp_filament.scene import Scene, SceneError, initial_states, initial_states3d, scene_from_dict


def test_3d_keys_need_dimension_3():
    for key in ("twist_ratio", "spin_drag", "end_moment", "noise_variance_z"):
        with pytest.raises(SceneError, match="needs filament.dimension = 3"):
            Scene(bu=1.0, **{key: 1.0})
    with pytest.raises(SceneError, match="twist_bc"):
        Scene(bu=1.0, twist_bc="held")
    with pytest.raises(SceneError, match="dimension must be 2 or 3"):
        Scene(bu=1.0, dimension=4)


@pytest.mark.parametrize("kw, key", [
    (dict(solver="dense"), "integrator.solver"), (dict(protocol="ramp", protocol_time=0.1), "drive.protocol"),
    (dict(kt=1e-3, scheme="bdf1"), r"\[thermal\]"), (dict(contact_strength=1.0), r"\[contact\]"),
    (dict(shear=1.0), r"\[flow\]"), (dict(precision="mixed"), "integrator.precision"),
    (dict(newton_test="fast"), "integrator.newton_test"),
    (dict(twist_ratio=0.0), "twist_ratio"), (dict(spin_drag=-1.0), "spin_drag"),
    (dict(twist_bc="clamped"), "twist_bc"), (dict(twist_bc="held", end_moment=1.0), "end_moment"),
    (dict(noise_variance_z=-1.0), "noise_variance_z")])
def test_3d_scene_refuses_what_it_lacks(kw, key):
    with pytest.raises(SceneError, match=key):
        Scene(bu=1.0, dimension=3, **kw)


def test_3d_scene_takes_the_newton_tests():
    """integrator.newton_test: the 2D names, the 2D default (None: "carried" for the chain)."""
    for test in ("update", "rate", "carried"):
        assert Scene(bu=1.0, dimension=3, newton_test=test).newton_test == test


def test_toml_keys_and_planar_start():
    """[filament] dimension etc. map to the fields; noise_variance_z = 0 gives the 2D scene's start
    (same in-plane angles, exactly planar quaternions); the default draws out-of-plane noise too."""
    d = {"filament": {"n_segments": 12, "dimension": 3, "twist_ratio": 0.5, "twist_bc": "held"},
         "drive": {"bu": 5.0}, "initial": {"noise_variance_z": 0.0, "seed": 4}, "ensemble": {"runs": 3}}
    sc = scene_from_dict(d)
    assert (sc.dimension, sc.twist_ratio, sc.twist_bc, sc.noise_variance_z) == (3, 0.5, "held", 0.0)
    p0, x1 = initial_states3d(sc)
    th2, _ = initial_states(Scene(bu=5.0, n_segments=12, seed=4, runs=3))
    assert p0.shape == (3, 12, 4) and x1.shape == (3, 3)
    np.testing.assert_allclose(2 * np.arctan2(p0[..., 3], p0[..., 0]), th2, rtol=0, atol=1e-20)
    assert np.all(p0[..., 1:3] == 0.0)
    p3, _ = initial_states3d(Scene(bu=5.0, n_segments=12, seed=4, runs=3, dimension=3))
    assert np.abs(p3[..., 1:3]).max() > 1e-9
    np.testing.assert_allclose(np.linalg.norm(p3, axis=-1), 1.0, rtol=1e-15)


def test_cli_run_writes_a_3d_store(tmp_path):
    """`warp-filament run` of a dimension = 3 scene: a store with /nodes (runs, n_times, N+1, 3),
    /frames_d1 (runs, n_times, N, 3), forces, status ok, end-to-end vector following the drive."""
    scene = tmp_path / "s.toml"
    scene.write_text('[filament]\nn_segments = 10\ndimension = 3\n[drive]\nbu = 20.0\n'
                     '[ensemble]\nruns = 2\n[integrator]\nuniform_steps = 200\n[output]\ntimes = 5\n')
    out = tmp_path / "s.h5"
    assert main(["run", str(scene), "--out", str(out), "--device", "cpu"]) == 0
    with h5py.File(out, "r") as f:
        assert f.attrs["dimension"] == 3
        assert f["nodes"].shape == (2, 5, 11, 3)
        assert f["frames_d1"].shape == (2, 5, 10, 3)
        assert f["forces"].shape == (2, 5, 6)
        assert list(f["status"][()]) == [0, 0]
        x, t = f["nodes"][()], f["t"][()]
        e2e = x[:, :, -1] - x[:, :, 0]
        np.testing.assert_allclose(e2e[..., 0] - e2e[:, :1, 0], np.broadcast_to(-2 * 20.0 * t, (2, 5)), atol=1e-13)
        d1 = f["frames_d1"][()]
        tg = np.diff(x, axis=2) * 10
        assert np.abs(np.einsum("rtic,rtic->rti", d1, tg)).max() < 1e-13
        # 3D classes and features of the final shapes, the same as topology.classify of the nodes
        # at the settle time (/settle_nodes, tau = classify.SETTLE_TAU) and at the end
        from warp_filament.classify import SETTLE_TAU
        from warp_filament.topology import classify as classify_3d
        from warp_filament.topology import twist
        xs = f["settle_nodes"][()]
        assert xs.shape == (2, 11, 3) and f["settle_nodes"].attrs["tau"] == SETTLE_TAU
        cls, feat = classify_3d(np.array([SETTLE_TAU, 1.0]), np.stack([xs, x[:, -1]], axis=1), f["status"][()])
        np.testing.assert_array_equal(f["class"][()], cls)
        np.testing.assert_array_equal(f["features/knot_determinant"][()], feat["knot_determinant"])
        np.testing.assert_allclose(f["features/twist"][()], twist(x[:, -1], d1[:, -1], closed=False))
        assert f["features/twist"].attrs["units"] == "turns" and "sha256" in f["class"].attrs


def test_api_run_dispatches_on_dimension():
    r = api.run(Scene(bu=20.0, n_segments=10, dimension=3, steps=200, output_times=3), device="cpu")
    assert r.nodes.shape == (1, 3, 11, 3) and r.info["dimension"] == 3 and r.status[0] == 0


def test_a_2d_scene_loads_nothing_of_3d():
    """Effects stay compile-time: running a 2D scene imports no 3D module (so builds no 3D kernel)."""
    import subprocess
    import sys

    code = ("import sys; from warp_filament import api; from warp_filament.scene import Scene; "
            "r = api.run(Scene(bu=10.0, n_segments=8, steps=100, output_times=2), device='cpu'); "
            "bad = [m for m in sys.modules if m.endswith(('rod3d', 'engine3d', 'api3d', 'store3d', 'reference3d'))]; "
            "print(bad); sys.exit(1 if bad or r.status[0] else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_a_3d_sweep_is_a_batch_of_3d_runs(tmp_path):
    """A sweep of a dimension = 3 scene: each point's runs are bit for bit api.run of the point's
    scene (run j from the scene's noise of run j), batched across points (batches of 3 cut through
    points); the merged store carries /quaternions, /nodes (P, R, n_times, N+1, 3), /frames_d1,
    six force components, the 3D classes and features with the twist; a map of a 3D scene is refused."""
    from warp_filament import store
    from warp_filament.mapping import map_from_dict
    from warp_filament.engine3d import simulate3d
    from warp_filament.sweep import _sweep_plan, run_sweep, sweep_from_dict
    from warp_filament.sweep import preflight_sweep

    def sweep_preflight(sw, out):
        return preflight_sweep(sw, out, device="cpu")["disk_bytes"]
    from warp_filament.topology import classify as classify_3d

    d = {"filament": {"n_segments": 8, "dimension": 3}, "integrator": {"uniform_steps": 201},
         "output": {"times": 4},
         "sweep": {"runs_per_point": 2, "batch_runs": 3, "axes": {"bu": [5.0, 20.0]}}}
    sw = sweep_from_dict(d)
    path = run_sweep(sw, tmp_path / "sw", device="cpu", stream=open(os.devnull, "w"))
    assert store.verify(path) is None
    with h5py.File(path) as f:
        assert f["nodes"].shape == (2, 2, 4, 9, 3) and f["quaternions"].shape == (2, 2, 4, 8, 4)
        assert f["frames_d1"].shape == (2, 2, 4, 8, 3) and f["forces"].shape == (2, 2, 4, 6)
        assert [x.label for x in f["quaternions"].dims] == ["point", "run", "tau", "link", "quaternion_component"]
        x, cls, tw, st = f["nodes"][()], f["class"][()], f["features/twist"][()], f["status"][()]
        xs = f["settle_nodes"][()]
        assert xs.shape == (2, 2, 9, 3) and [x.label for x in f["settle_nodes"].dims][:2] == ["point", "run"]
    assert np.all(st == 0)
    for j, bu in enumerate((5.0, 20.0)):
        sc = sw.point_scenes[j]
        assert sc.bu == bu and sc.runs == 2
        kw = api.simulate_kwargs(sc, first_step=_sweep_plan(sw)[0], steps=201)   # the sweep's one grid
        ref = simulate3d(*initial_states3d(sc), RunParams(*api.run_params(sc)), **split(**kw), device="cpu")
        np.testing.assert_array_equal(x[j], ref.nodes)
        np.testing.assert_array_equal(xs[j], ref.settle_nodes)        # the classes from the settle state
        two = np.stack([ref.settle_nodes, ref.nodes[:, -1]], axis=1)
        np.testing.assert_array_equal(cls[j], classify_3d(np.array([ref.settle_tau, 1.0]), two, ref.status)[0])
        assert np.all(np.isfinite(tw[j]))
    from warp_filament import validate
    est = sweep_preflight(sw, tmp_path / "sw2")
    assert est == validate.sweep_bytes(4, 8, 4, 3) > validate.sweep_bytes(4, 8, 4, 2)   # 3D records are wider
    with pytest.raises(SceneError, match="maps of 3D scenes"):
        map_from_dict({"filament": {"n_segments": 8, "dimension": 3}, "map": {"bu": [1.0, 10.0]}})

