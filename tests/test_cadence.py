"""Classes do not depend on the record cadence (issue 34): the engine records the settle state at
tau_s = classify.SETTLE_TAU whatever ``[output] times`` is, and every store classifies from
(settle state, final record).

The runs: N = 20, 2000 uniform steps, growth_m = 8, seed 0, 8 runs at Bu = 1.07 (the flip/loop
coexistence zone: flips, loops and two Newton failures, unsettled) and at Bu = 3000 (loops and
two late S-shapes, knots, which the previous rule -- the last two records -- called unsettled with
11 records and knots with 51).  With growth_m = 8 the geometric start ends at tau = 9 / 2000, before
the first record of 201 (1/200), so every cadence has the same grid: the runs differ only at the
Newton tolerance (rtol 1e-10: the kernel launches end at the records, and the carried Newton rate
test restarts at each launch, kernels/newton.py), measured up to 6e-12 in the settle state at
Bu = 3000;
hence the settle state equal to 1e-8, the settle features to 1e-6 relative, the classes exactly.
"""
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from warp_filament import Scene, run
from warp_filament.api import run_to_store
from warp_filament.classify import CLASS_CODES, SETTLE_TAU, classify, settle_records
from warp_filament.grid import make_grid
from warp_filament.sweep import run_sweep, sweep_from_dict

TIMES = (6, 11, 51, 201)
BASE = dict(n_segments=20, steps=2000, growth_m=8, runs=8, seed=0)
SETTLE_FEATURES = ("settle_ratio", "settle_ratio_x1", "settle_speed", "crossings_prev", "crossings", "u_ratio",
                   "turning")


def read(path, lead=()):
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in ("class", "settle_q", "tau", "q", "status", "grid") if k in f}
        out["features"] = {k: f["features"][k][()] for k in f["features"]}
        out["settle_tau"] = float(f["settle_q"].attrs["tau"])
    return out


def same_classes_and_features(stores):
    ref = stores[51]
    for times, s in stores.items():
        np.testing.assert_array_equal(s["class"], ref["class"], err_msg=f"times = {times}")
        assert s["settle_tau"] == SETTLE_TAU
        np.testing.assert_allclose(s["settle_q"], ref["settle_q"], rtol=0, atol=1e-8, err_msg=f"times = {times}")
        for k in SETTLE_FEATURES:
            np.testing.assert_allclose(s["features"][k], ref["features"][k], rtol=1e-6, atol=1e-9,
                                       err_msg=f"times = {times}: features/{k}")


@pytest.fixture(scope="module")
def run_stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("cadence")
    out = {}
    for bu in (1.07, 3000.0):
        for times in TIMES:
            _, path = run_to_store(Scene(bu=bu, output_times=times, **BASE), d / f"r{bu}_{times}.h5", device="cpu")
            out[bu, times] = read(path)
    return out


@pytest.mark.parametrize("bu", [1.07, 3000.0])
def test_run_store_classes_do_not_depend_on_output_times(run_stores, bu):
    stores = {t: run_stores[bu, t] for t in TIMES}
    for s in stores.values():
        np.testing.assert_array_equal(s["grid"], stores[51]["grid"])    # one grid: the cadence alone varies
    same_classes_and_features(stores)
    cls = stores[51]["class"]
    if bu == 1.07:       # some settled (flips, loops), some not (failed runs)
        assert {CLASS_CODES["flip"], CLASS_CODES["loop"], CLASS_CODES["unsettled"]} <= set(cls.tolist())
    else:                # loops and late S-shapes (knots)
        assert {CLASS_CODES["loop"], CLASS_CODES["knot"]} <= set(cls.tolist())


@pytest.mark.parametrize("bu", [1.07, 3000.0])
def test_classes_with_51_records_are_the_previous_rule(run_stores, bu):
    """With the paper's 51 records the settle state is the second-to-last record (tau = 0.98), so
    the new rule is the previous one (the last two records), bit for bit."""
    s = run_stores[bu, 51]
    np.testing.assert_array_equal(s["settle_q"], s["q"][:, -2])
    old, feats = classify(s["tau"], s["q"], s["status"])
    np.testing.assert_array_equal(s["class"], old)
    for k in SETTLE_FEATURES:
        np.testing.assert_array_equal(s["features"][k], feats[k])


def test_the_previous_rule_depended_on_the_cadence(run_stores):
    """The case of issue 34: late S-shapes at Bu = 3000, unsettled by the last two of 11 records
    (tau 0.9 and 1), knots by the last two of 51 and by the settle state whatever the cadence."""
    s11, s51 = run_stores[3000.0, 11], run_stores[3000.0, 51]
    old11 = classify(s11["tau"], s11["q"], s11["status"])[0]
    assert np.any(old11 != s51["class"])
    np.testing.assert_array_equal(s11["class"], s51["class"])
    new11 = classify(*settle_records(s11["tau"], s11["q"], s11["settle_q"]), s11["status"])[0]
    np.testing.assert_array_equal(new11, s11["class"])


def test_api_run_classes_are_the_stores(run_stores):
    r = run(Scene(bu=3000.0, output_times=6, **BASE), device="cpu")
    assert r.settle_q.shape == (8, 22) and r.settle_tau == SETTLE_TAU and r.q.shape[1] == 6
    np.testing.assert_array_equal(r.classes, run_stores[3000.0, 6]["class"])
    np.testing.assert_array_equal(r.settle_q, run_stores[3000.0, 6]["settle_q"])


def sweep_def(times, keep="all"):
    return sweep_from_dict({"filament": {"n_segments": 20}, "initial": {"seed": 0},
                            "integrator": {"uniform_steps": 2000, "growth_m": 8},
                            "output": {"times": times, "keep": keep},
                            "sweep": {"runs_per_point": 8, "batch_runs": 6, "axes": {"bu": [1.07, 3000.0]}}})


def test_sweep_classes_do_not_depend_on_output_times(tmp_path, run_stores):
    stores = {}
    for times in TIMES:
        path = run_sweep(sweep_def(times), tmp_path / f"s{times}", device="cpu", stream=open("/dev/null", "w"))
        stores[times] = read(path)
        assert stores[times]["settle_q"].shape == (2, 8, 22)
    same_classes_and_features(stores)
    for j, bu in enumerate((1.07, 3000.0)):          # the sweep's runs are the run stores' runs
        np.testing.assert_array_equal(stores[51]["class"][j], run_stores[bu, 51]["class"])
    # output.keep = "final": batch files and merged store keep the final record, the classes the same
    path = run_sweep(sweep_def(11, keep="final"), tmp_path / "final", device="cpu", stream=open("/dev/null", "w"))
    with h5py.File(tmp_path / "final" / "batches" / "batch_00000.h5", "r") as h:
        assert h["q"].shape[1] == 1 and "settle_q" in h
    fin = read(path)
    assert fin["q"].shape[2] == 1
    np.testing.assert_array_equal(fin["class"], stores[51]["class"])


def test_batch_files_without_settle_state_are_computed_again(tmp_path):
    """A batch file of an older version (no /settle_q) is reported and recomputed on resume."""
    import io

    sw = sweep_def(6)
    out = tmp_path / "s"
    path = run_sweep(sw, out, device="cpu", stream=io.StringIO())
    with h5py.File(path, "r") as f:
        before = f["class"][()], f["settle_q"][()]
    with h5py.File(out / "batches" / "batch_00001.h5", "a") as h:
        del h["settle_q"]
    log = io.StringIO()
    path = run_sweep(sw, out, device="cpu", stream=log)
    assert "batch_00001.h5: damaged (no /settle_q); computing it again" in log.getvalue()
    with h5py.File(path, "r") as f:
        np.testing.assert_array_equal(f["class"][()], before[0])
        np.testing.assert_array_equal(f["settle_q"][()], before[1])


def test_settle_time_is_a_grid_point_whatever_the_uniform_steps():
    """uniform_steps a multiple of 50: 0.98 is a uniform point, the grid unchanged; otherwise it is
    inserted (one step more), every record time kept."""
    for steps, times in ((2000, 51), (200, 11), (20, 11), (30, 4), (40, 5)):
        plain = make_grid(steps, 1e-10, 2, times)
        g = make_grid(steps, 1e-10, 2, times, points=(SETTLE_TAU,))
        assert np.any(g == SETTLE_TAU) or np.min(np.abs(g - SETTLE_TAU)) <= 1e-12
        if steps % 50 == 0:
            np.testing.assert_array_equal(g, plain)
        else:
            assert len(g) == len(plain) + 1 and set(plain.tolist()) <= set(g.tolist())
    r = run(Scene(bu=20.0, n_segments=10, steps=30, growth_m=8, output_times=4, runs=2), device="cpu")
    assert r.settle_tau == SETTLE_TAU and r.q.shape[1] == 4 and np.all(r.status == 0)


def test_cli_run_stores_the_settle_state(tmp_path):
    (tmp_path / "s.toml").write_text(textwrap.dedent("""
        [filament]
        n_segments = 20
        [drive]
        bu = 3000.0
        [ensemble]
        runs = 8
        [integrator]
        uniform_steps = 2000
        growth_m = 8
        [output]
        times = 11
        """))
    out = tmp_path / "r.h5"
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "run", str(tmp_path / "s.toml"), "--out", str(out),
                        "--device", "cpu"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    s = read(out)
    ref = run(Scene(bu=3000.0, output_times=51, **BASE), device="cpu")
    np.testing.assert_array_equal(s["class"], ref.classes)
    with h5py.File(out, "r") as f:
        assert f["settle_q"].dims[1].label == "component" and "units" in f["settle_q"].attrs


def test_3d_classes_do_not_depend_on_output_times(tmp_path):
    """3D runs (N = 10, Bu = 20: flips, and 3000: unsettled, 4 runs) classify from /settle_nodes and
    the final nodes: the same classes and settle nodes for every cadence, the previous rule's with 51
    records."""
    from warp_filament.topology import classify as classify_3d

    got = {}
    for times in TIMES:
        for bu in (20.0, 3000.0):
            sc = Scene(bu=bu, n_segments=10, dimension=3, steps=2000, growth_m=8, runs=4, seed=1, output_times=times)
            _, path = run_to_store(sc, tmp_path / f"3d_{bu}_{times}.h5", device="cpu")
            with h5py.File(path, "r") as f:
                got[bu, times] = {k: f[k][()] for k in ("class", "settle_nodes", "nodes", "tau", "status")}
                assert f["settle_nodes"].attrs["tau"] == SETTLE_TAU
    for bu in (20.0, 3000.0):
        ref = got[bu, 51]
        np.testing.assert_array_equal(ref["settle_nodes"], ref["nodes"][:, -2])
        np.testing.assert_array_equal(ref["class"], classify_3d(ref["tau"], ref["nodes"], ref["status"])[0])
        for times in TIMES:
            np.testing.assert_array_equal(got[bu, times]["class"], ref["class"], err_msg=f"Bu {bu}, times {times}")
            np.testing.assert_allclose(got[bu, times]["settle_nodes"], ref["settle_nodes"], rtol=0, atol=1e-8)
    assert set(got[20.0, 51]["class"].tolist()) == {CLASS_CODES["flip"]}
    assert set(got[3000.0, 51]["class"].tolist()) == {CLASS_CODES["unsettled"]}
