"""One validation layer for every entry point (issue 15): engine.simulate, Scene, sweep and map files,
output paths, sizes, durable stores, rerun, exit codes.  Engine-running tests use one tiny kernel
variant (N = 6, float64, chain, no clamp, forces on)."""
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from warp_filament import Scene, store
from warp_filament.cli import EXIT_FLAGGED, EXIT_INPUT, EXIT_INTERRUPTED, main
from warp_filament.engine import simulate
from warp_filament.options import Numerics, RunParams, SaveAt, split
from warp_filament.mapping import map_from_dict
from warp_filament.scene import SceneError, scene_from_dict
from warp_filament.sweep import run_sweep, sweep_from_dict
from warp_filament import validate

ROOT = Path(__file__).resolve().parents[1]
OK_SCENE = "[filament]\nn_segments = 6\n[drive]\nbu = 50.0\n[ensemble]\nruns = 3\n" \
           "[integrator]\nuniform_steps = 200\ngrowth_m = 8\n[output]\ntimes = 5\n"
FLAGGED_SCENE = OK_SCENE.replace("uniform_steps = 200", "uniform_steps = 40").replace("growth_m = 8", "growth_m = 4") \
    .replace("bu = 50.0", "bu = 5.0")


def env():
    """The child's environment: this tree first on the path, the parent's Warp kernel cache (an empty
    WARP_CACHE_PATH would make Warp cache into the working directory)."""
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def th(runs=2, n=6, seed=0):
    return np.cumsum(np.random.default_rng(seed).normal(0.0, 1e-7, (runs, n)), axis=1)


# ------------------------------------------------------------------ engine.simulate

@pytest.mark.parametrize("change, field", [
    (dict(x1=np.zeros((1, 2))), "x1"),                 # fewer rows than runs: read out of bounds before
    (dict(x1=np.zeros((2, 3))), "x1"),
    (dict(gamma=-1.0), "filament.gamma"),
    (dict(a=5.0), "drive.a"),
    (dict(bu=0.0), "drive.bu"),
    (dict(bu=np.array([10.0, np.nan])), "drive.bu"),
    (dict(bu=[10.0, 10.0, 10.0]), "drive.bu"),
    (dict(bu="10"), "drive.bu"),
    (dict(theta0=th(2, 2)), "filament.n_segments"),
    (dict(theta0=np.zeros(6)), "theta0"),
    (dict(theta0=np.zeros((2, 6), dtype=complex)), "theta0"),
    (dict(clamp=-1.0), "clamp.c"),
    (dict(t_final=0.0), "drive.t_final"),
    (dict(t_final=0.2), "drive.t_final"),            # Bu t_final >= 1
    (dict(steps=200.5), "integrator.uniform_steps"),
    (dict(steps=10**9), "integrator.uniform_steps"),
    (dict(steps=201), "integrator.uniform_steps"),            # not a multiple of times - 1
    (dict(times=1), "output.times"),
    (dict(scheme="rk4"), "integrator.scheme"),
    (dict(solver="qr"), "integrator.solver"),
    (dict(precision="float16"), "integrator.precision"),
    (dict(kt=1e-3), "bdf1"),
    (dict(contact=(0.01, 1.0)), "solver = 'dense'"),
    (dict(contact=(1.0, 1.0), solver="dense"), "contact.range"),
    (dict(seeds=[1, 2, 3]), "params.seeds"),
    (dict(seeds=[0.5, 1.0]), "seeds"),
    (dict(block_dim=0), "block_dim"),
    (dict(max_newton=2.5), "integrator.max_newton"),
])
def test_simulate_refuses_bad_arguments_naming_them(change, field):
    kw = dict(theta0=th(), x1=np.zeros((2, 2)), bu=10.0, a=0.0, clamp=0.0, gamma=0.5, t_final=0.09, seeds=None)
    kw.update(change)
    th0, x1 = kw.pop("theta0"), kw.pop("x1")
    params = RunParams(*(kw.pop(k) for k in ("bu", "a", "clamp", "gamma", "t_final", "seeds")))
    kw = {"steps": 200, "growth_m": 8, "times": 5, **kw}
    with pytest.raises(SceneError, match=field.replace("(", r"\(").replace(")", r"\)")) as e:
        simulate(th0, x1, params, **split(**kw), device="cpu")
    assert "\n" not in str(e.value)


def test_scene_and_engine_share_the_messages():
    """The same bad value gives the same message through the scene and through simulate."""
    for scene_kw, sim_kw in ((dict(gamma=-1.0), dict(gamma=-1.0)), (dict(a=5.0), dict(a=5.0)),
                             (dict(steps=201, output_times=5), dict(steps=201))):
        with pytest.raises(SceneError) as s:
            Scene(bu=10.0, n_segments=6, **scene_kw)
        args = dict(bu=10.0, a=0.0, gamma=0.5)
        args.update({k: v for k, v in sim_kw.items() if k in args})
        with pytest.raises(SceneError) as e:
            simulate(th(), np.zeros((2, 2)), RunParams(args["bu"], args["a"], 0.0, args["gamma"], 0.09),
                     numerics=Numerics(steps=sim_kw.get("steps", 200), growth_m=8), save=SaveAt(times=5), device="cpu")
        assert str(s.value).split(",")[0] == str(e.value).split(",")[0], (str(s.value), str(e.value))


def test_whole_floats_are_integers_everywhere():
    s = scene_from_dict({"filament": {"n_segments": 30.0}, "drive": {"bu": 10.0}, "ensemble": {"runs": 8.0},
                         "initial": {"seed": 2.0}, "output": {"times": 11.0}, "integrator": {"uniform_steps": 2000.0}})
    for name in ("n_segments", "runs", "seed", "output_times", "steps"):
        assert type(getattr(s, name)) is int, name
    assert s.n_steps == 2000
    with pytest.raises(SceneError, match="filament.n_segments must be an integer"):
        scene_from_dict({"filament": {"n_segments": 30.5}, "drive": {"bu": 10.0}})
    with pytest.raises(SceneError, match="ensemble.runs must be an integer"):
        scene_from_dict({"drive": {"bu": 10.0}, "ensemble": {"runs": True}})
    sw = sweep_from_dict({"sweep": {"runs_per_point": 4.0, "batch_runs": 2.0, "axes": {"bu": {"log": [1, 10, 3.0]}}}})
    assert (sw.runs_per_point, sw.batch_runs, len(sw.points)) == (4, 2, 3)
    sp = map_from_dict({"map": {"bu": [1, 10], "runs_per_point": 8.0, "start_points": 3.0}})
    assert type(sp.runs_per_point) is int and type(sp.start_points) is int


@pytest.mark.parametrize("d, field", [
    ({"drive": {"bu": 10.0}, "ensemble": {"runs": 1e9}}, None),       # Scene is fine; preflight refuses
    ({"sweep": {"runs_per_point": 1e9, "axes": {"bu": [1.0]}}}, "sweep.runs_per_point"),
    ({"sweep": {"axes": {"bu": {"log": [1, 10, 1e9]}}}}, "sweep.axes.bu"),
    ({"sweep": {"axes": {"bu": {"lin": [1, 10, 1000]}, "a": {"lin": [0, 1, 1000]}, "gamma": {"lin": [0.1, 1, 100]}}}},
     "sweep.axes"),
    ({"sweep": {"axes": {"bu": [[1.0, 2.0]]}}}, "sweep.axes.bu"),
    ({"sweep": {"axes": {"bu": {"log": [1, 10, "3"]}}}}, "sweep.axes.bu"),
    ({"sweep": {"axes": {"bu": "1"}}}, "sweep.axes.bu"),
    ({"sweep": {"runs_per_point": "4", "axes": {"bu": [1.0]}}}, "sweep.runs_per_point"),
    ({"map": {"bu": [1.0, 10.0], "p_min": "0.1"}}, "map.p_min"),
    ({"map": {"bu": [1.0, "10"]}}, "map.bu"),
    ({"map": {"bu": [1.0, 10.0], "runs_per_point": 1e12}}, "map.runs_per_point"),
    ({"map": {"bu": [1.0, 10.0]}, "filament": {"n_segments": 2}}, "filament.n_segments"),
])
def test_absurd_sizes_and_wrong_types_are_refused_before_allocating(d, field):
    t0 = time.perf_counter()
    if field is None:
        s = scene_from_dict(d)
        with pytest.raises(SceneError, match="ensemble.runs = 1000000000.*at most \\d+ runs fit"):
            validate.preflight_run(s, device="cpu")
    else:
        with pytest.raises(SceneError, match=field.replace(".", r"\.")):
            (map_from_dict if "map" in d else sweep_from_dict)(d)
    assert time.perf_counter() - t0 < 5.0


# ------------------------------------------------------------------ paths and the CLI

def cli(*args):
    """Run the CLI in-process; (status, stderr lines)."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as e:          # argparse errors (one line, status 2)
            rc = e.code
    return rc, [ln for ln in err.getvalue().splitlines() if ln.strip()]


def test_output_paths_are_checked_before_computing(tmp_path):
    (tmp_path / "s.toml").write_text(OK_SCENE)
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir.h5").mkdir()
    for out, words in ((tmp_path / "missing" / "x.h5", "does not exist"), (tmp_path / "dir.h5", "is a directory"),
                       (tmp_path / "file" / "x.h5", "not a folder")):
        before = sorted(p.name for p in tmp_path.rglob("*"))
        rc, err = cli("run", tmp_path / "s.toml", "--out", out, "--device", "cpu")
        assert rc == EXIT_INPUT and len(err) == 1 and words in err[0] and str(out) in err[0], err
        assert sorted(p.name for p in tmp_path.rglob("*")) == before
    (tmp_path / "w.toml").write_text(OK_SCENE + "[sweep]\n[sweep.axes]\nbu = [50.0]\n")
    rc, err = cli("sweep", tmp_path / "w.toml", "--out", tmp_path / "file", "--device", "cpu")
    assert rc == EXIT_INPUT and "not a folder" in err[0]
    if os.geteuid() != 0:            # root writes through the permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        rc, err = cli("run", tmp_path / "s.toml", "--out", ro / "x.h5", "--device", "cpu")
        assert rc == EXIT_INPUT and "cannot write" in err[0]


def test_disk_room_is_checked(tmp_path):
    with pytest.raises(SceneError, match="disk has"):
        validate.check_disk(tmp_path / "x.h5", 10**18)
    validate.check_disk(tmp_path / "x.h5", 10)


@pytest.mark.parametrize("make, words", [
    (lambda p: p.mkdir(), "is a directory"),
    (lambda p: p.write_bytes(b"\xff\xfe\x00bad"), "UTF-8"),
    (lambda p: p.write_text("[drive\nbu = 1"), "not valid TOML"),
    (lambda p: None, "no such file"),
])
def test_bad_input_files_give_one_line(tmp_path, make, words):
    f = tmp_path / "in.toml"
    make(f)
    for cmd in ("run", "sweep", "map"):
        rc, err = cli(cmd, f, "--out", tmp_path / "out", "--device", "cpu")
        assert rc == EXIT_INPUT and len(err) == 1 and words in err[0], (cmd, err)
        assert not (tmp_path / "out").exists()


def test_empty_npy_and_non_hdf5_stores(tmp_path):
    (tmp_path / "q0.npy").write_bytes(b"")
    (tmp_path / "s.toml").write_text(OK_SCENE + '[initial]\nfile = "q0.npy"\n')
    rc, err = cli("run", tmp_path / "s.toml", "--out", tmp_path / "x.h5", "--device", "cpu")
    assert rc == EXIT_INPUT and "initial.file" in err[0] and not (tmp_path / "x.h5").exists()
    for cmd in (("rerun", tmp_path / "s.toml", "--out", tmp_path / "y.h5"),
                ("plot", "shapes", tmp_path / "s.toml", "--out", tmp_path / "y.png"),
                ("rerun", tmp_path, "--out", tmp_path / "y.h5")):
        rc, err = cli(*cmd)
        assert rc == EXIT_INPUT and len(err) == 1 and ("HDF5" in err[0] or "directory" in err[0]), err
    assert not (tmp_path / "y.h5").exists() and not (tmp_path / "y.png").exists()


def test_bench_arguments_are_checked():
    rc, err = cli("bench", "--device", "cpu", "--runs", "x")
    assert rc == EXIT_INPUT and len(err) == 1
    rc, err = cli("bench", "--device", "cpu", "--solver", "chain", "--runs", "2", "--n", "2", "--steps", "20")
    assert rc == EXIT_INPUT and "filament.n_segments" in err[0]


# ------------------------------------------------------------------ stores, rerun, exit codes (engine)

def test_run_exit_status_flags_and_rerun_names_every_differing_dataset(tmp_path):
    (tmp_path / "ok.toml").write_text(OK_SCENE)
    (tmp_path / "bad.toml").write_text(FLAGGED_SCENE)
    assert cli("run", tmp_path / "ok.toml", "--out", tmp_path / "ok.h5", "--device", "cpu")[0] == 0
    assert store.verify(tmp_path / "ok.h5") is None
    rc, _ = cli("run", tmp_path / "bad.toml", "--out", tmp_path / "bad.h5", "--device", "cpu")
    assert rc == EXIT_FLAGGED and np.any(store.read(tmp_path / "bad.h5")["status"] != 0)
    rc, _ = cli("run", tmp_path / "bad.toml", "--out", tmp_path / "bad2.h5", "--device", "cpu", "--allow-flagged")
    assert rc == 0
    # a sweep with flagged runs: the store is written, exit 3 unless --allow-flagged
    sweep = FLAGGED_SCENE.replace("[ensemble]\nruns = 3\n", "") + "[sweep]\nruns_per_point = 2\n[sweep.axes]\nbu = [5.0]\n"
    (tmp_path / "bad_sweep.toml").write_text(sweep)
    rc, _ = cli("sweep", tmp_path / "bad_sweep.toml", "--out", tmp_path / "sw", "--device", "cpu")
    assert rc == EXIT_FLAGGED and np.any(store.datasets(tmp_path / "sw" / "sweep.h5")["/status"] != 0)
    rc, _ = cli("sweep", tmp_path / "bad_sweep.toml", "--out", tmp_path / "sw", "--device", "cpu", "--allow-flagged")
    assert rc == 0                                      # resumed: nothing recomputed, same store
    # rerun: identical, leaves no temporary file
    tmpdir = Path(tempfile.gettempdir())
    before = set(tmpdir.glob("wf_rerun_*"))
    rc, _ = cli("rerun", tmp_path / "ok.h5", "--out", tmp_path / "again.h5", "--device", "cpu")
    assert rc == 0 and set(tmpdir.glob("wf_rerun_*")) == before
    assert not list(tmp_path.glob("*.partial"))
    # tamper with /status and /forces: rerun names both (q untouched)
    with h5py.File(tmp_path / "ok.h5", "r+") as f:
        f["status"][0] = 1
        f["forces"][0, 0, 0] += 1.0
    assert "fails its checksum" in store.verify(tmp_path / "ok.h5")
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["rerun", str(tmp_path / "ok.h5"), "--out", str(tmp_path / "again2.h5"), "--device", "cpu"])
    assert rc == 1 and "/status" in out.getvalue() and "/forces" in out.getvalue() and "/q," not in out.getvalue()
    assert set(tmpdir.glob("wf_rerun_*")) == before


def test_damaged_batch_is_named_and_recomputed(tmp_path):
    import io

    d = {"filament": {"n_segments": 6}, "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": 5},
         "sweep": {"runs_per_point": 2, "batch_runs": 2, "axes": {"bu": [50.0, 60.0]}}}
    ref = run_sweep(sweep_from_dict(d), tmp_path / "a", device="cpu", stream=io.StringIO())
    want = store.datasets(ref)
    b1 = tmp_path / "a" / "batches" / "batch_00001.h5"
    b1.write_bytes(b1.read_bytes()[: b1.stat().st_size // 2])            # truncated
    log = io.StringIO()
    got = store.datasets(run_sweep(sweep_from_dict(d), tmp_path / "a", device="cpu", stream=log))
    assert "batch_00001.h5: damaged" in log.getvalue() and "batch_00000" not in log.getvalue()
    assert store.verify(ref) is None and set(got) == set(want)
    for k in want:
        nan = np.asarray(want[k]).dtype.kind in "fc"
        assert np.array_equal(got[k], want[k], equal_nan=nan), k


def test_ctrl_c_stops_with_one_line(tmp_path):
    """SIGINT once the integration is under way (its first progress line): one line, status 130, no
    store and no temporary file."""
    (tmp_path / "s.toml").write_text(OK_SCENE.replace("runs = 3", "runs = 2000").replace("uniform_steps = 200",
                                                                                          "uniform_steps = 100000"))
    p = subprocess.Popen([sys.executable, "-m", "warp_filament.cli", "run", str(tmp_path / "s.toml"), "--out",
                          str(tmp_path / "x.h5"), "--device", "cpu"], env=env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True,
                         # as at a terminal: a suite started in the background (bash without job
                         # control) ignores SIGINT, and Python then installs no handler in the child
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = []
    for line in p.stderr:
        seen.append(line)
        if line.strip().startswith("step "):
            break
    assert p.poll() is None, "".join(seen)
    p.send_signal(signal.SIGINT)
    _, rest = p.communicate(timeout=120)
    err = "".join(seen) + rest
    lines = [ln for ln in err.splitlines() if ln.startswith("warp-filament") or "Traceback" in ln]
    assert p.returncode == EXIT_INTERRUPTED, err[-2000:]
    assert lines == ["warp-filament: interrupted (a sweep or map resumes with the same command)"], err[-2000:]
    assert not (tmp_path / "x.h5").exists() and not list(tmp_path.glob("*.partial"))


def test_python_run_checks_its_arguments():
    from warp_filament import run

    sc = Scene(bu=50.0, n_segments=6, runs=2, steps=200, growth_m=8, output_times=5)
    with pytest.raises(SceneError, match="scene must be a warp_filament.Scene"):
        run({"bu": 50.0}, device="cpu")
    with pytest.raises(SceneError, match="states: theta0"):
        run(sc, device="cpu", states=(np.zeros((3, 6)), np.zeros((3, 2))))
    with pytest.raises(SceneError, match="states: x1"):
        run(sc, device="cpu", states=(th(2, 6), np.zeros((2, 1))))
    with pytest.raises(ValueError, match="--device"):
        run(sc, device="gpu0")
