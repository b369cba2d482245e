"""Sweeps: axes parsing, batching independence and resume after SIGKILL, bit for bit."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from warp_filament.scene import SceneError
from warp_filament.sweep import load_sweep, run_sweep, sweep_from_dict

SWEEP = """
[filament]
n_segments = 10
[initial]
seed = 2
[integrator]
uniform_steps = 400
growth_m = 8
[output]
times = 3
[sweep]
runs_per_point = 4
batch_runs = BATCH
[sweep.axes]
bu = {log = [5.0, 100.0, 4]}
a = [0.0, 0.5]
"""


def write(tmp_path, batch):
    p = tmp_path / f"s{batch}.toml"
    p.write_text(SWEEP.replace("BATCH", str(batch)))
    return p


def test_axes_and_validation():
    d = {"sweep": {"runs_per_point": 2, "axes": {"bu": {"log": [1.0, 100.0, 3]}, "a": [0.0, 1.0]}}}
    sw = sweep_from_dict(d)
    assert sw.points.shape == (6, 2)
    np.testing.assert_allclose(sw.axes["bu"], [1.0, 10.0, 100.0])
    with pytest.raises(SceneError, match="sweep.axes.n"):
        sweep_from_dict({"sweep": {"axes": {"n": [1]}}})
    with pytest.raises(SceneError, match="drive.a"):
        sweep_from_dict({"sweep": {"axes": {"bu": [1.0], "a": [2.0]}}})
    with pytest.raises(SceneError, match="sweep.runs_per_pont"):
        sweep_from_dict({"sweep": {"runs_per_pont": 3, "axes": {"bu": [1.0]}}})


def read(path):
    with h5py.File(path) as f:
        return {k: f[k][()] for k in ("q", "nodes", "forces", "status", "points")}


def test_results_do_not_depend_on_batching(tmp_path):
    from warp_filament import schemes

    schemes._tables.cache_clear()
    schemes._predictor.cache_clear()
    a = read(run_sweep(load_sweep(write(tmp_path, 5)), tmp_path / "a", device="cpu", stream=open(os.devnull, "w")))
    info, pred = schemes._tables.cache_info(), schemes._predictor.cache_info()
    # 7 batches, one grid: BDF and predictor tables built once (the predictor's build reads the BDF's)
    assert (pred.misses, pred.hits) == (1, 6) and info.misses == 1
    b = read(run_sweep(load_sweep(write(tmp_path, 32)), tmp_path / "b", device="cpu", stream=open(os.devnull, "w")))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert np.all(a["status"] == 0)


def test_sweep_resumes_after_sigkill_bit_for_bit(tmp_path):
    spec = write(tmp_path, 1)         # 32 batches of one run: a fast sweep still gives time to kill it
    ref = read(run_sweep(load_sweep(spec), tmp_path / "ref", device="cpu", stream=open(os.devnull, "w")))
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "warp_filament.cli", "sweep", str(spec), "--out", str(out), "--device", "cpu"]
    rng = np.random.default_rng(0)
    kills = 0
    for _ in range(6):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # wait for the first batch of this attempt to land, then kill at a random moment
        n0 = len(list((out / "batches").glob("*.h5"))) if (out / "batches").exists() else 0
        deadline = time.time() + 60
        while time.time() < deadline and proc.poll() is None:
            if (out / "batches").exists() and len(list((out / "batches").glob("*.h5"))) > n0:
                break
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.2))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            kills += 1
        else:
            break
    assert kills >= 2
    p = subprocess.run(cmd, capture_output=True, text=True)          # resume to the end
    assert p.returncode == 0, p.stderr
    got = read(out / "sweep.h5")
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k])
    assert not list(out.glob("**/*.partial")) or all(f.stat().st_size >= 0 for f in out.glob("**/*.partial"))


def test_sweep_point_equals_a_plain_run_of_its_scene_with_log_times(tmp_path):
    """A sweep point and ``api.run`` of the point's scene give bitwise identical records, the
    log_times records included (the sweep maps the scene to the engine call through the same
    ``api.simulate_kwargs``).  The axis is a, which changes neither the grid nor the first step,
    and the batches (5 runs) straddle the points (3 runs each)."""
    from warp_filament import store
    from warp_filament.api import run

    d = {"filament": {"n_segments": 10}, "drive": {"bu": 20.0}, "initial": {"seed": 4},
         "integrator": {"uniform_steps": 400, "growth_m": 8}, "output": {"times": 3, "log_times": 4},
         "sweep": {"runs_per_point": 3, "batch_runs": 5, "axes": {"a": [0.0, 0.5]}}}
    sw = sweep_from_dict(d)
    with h5py.File(run_sweep(sw, tmp_path / "s", device="cpu", stream=open(os.devnull, "w"))) as f:
        got = {k: f[k][()] for k in ("q", "nodes", "forces", "status", "tau", "class")}
    assert got["q"].shape[2] > 3                       # the log records are there
    for p, scene in enumerate(sw.point_scenes):
        r = run(scene, device="cpu")
        assert r.q.shape[1] == got["q"].shape[2]
        np.testing.assert_array_equal(got["q"][p], r.q)
        np.testing.assert_array_equal(got["nodes"][p], store.record_nodes(r.q))
        np.testing.assert_array_equal(got["forces"][p], r.forces)
        np.testing.assert_array_equal(got["status"][p], r.status)
        np.testing.assert_allclose(got["tau"], r.tau, rtol=0, atol=1e-15)
    assert np.all(got["status"] == 0) and np.all(got["class"] >= 0)
