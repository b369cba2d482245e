"""``warp-filament summary``: the counts of every class equal what /class holds, per point of a
sweep store and once for a run store; ``run`` and ``sweep`` print the same table."""
import contextlib
import csv
import io
import json

import h5py
import numpy as np
import pytest

from warp_filament.classify import CLASS_CODES
from warp_filament.cli import main
from warp_filament.stats import wilson_interval

SCENE = """[filament]
n_segments = 10
[drive]
bu = 20.0
[ensemble]
runs = 4
[integrator]
uniform_steps = 200
growth_m = 8
[output]
times = 5
"""
SWEEP = SCENE + """[sweep]
runs_per_point = 3
[sweep.axes]
bu = [5.0, 500.0]
"""


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """(run store, sweep folder, stdout of run, stdout of sweep), made through the CLI on the CPU."""
    d = tmp_path_factory.mktemp("summary")
    (d / "scene.toml").write_text(SCENE)
    (d / "sweep.toml").write_text(SWEEP)
    outs = []
    for argv in (["run", str(d / "scene.toml"), "--out", str(d / "run.h5"), "--device", "cpu"],
                 ["sweep", str(d / "sweep.toml"), "--out", str(d / "sw"), "--device", "cpu"]):
        cap = io.StringIO()
        with contextlib.redirect_stdout(cap):
            assert main(argv + ["--allow-flagged"]) == 0
        outs.append(cap.getvalue())
    return d / "run.h5", d / "sw", *outs


def summary_json(path, capsys):
    assert main(["summary", str(path), "--format", "json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_sweep_summary_counts_equal_class(stores, capsys):
    _, folder, _, _ = stores
    s = summary_json(folder, capsys)
    with h5py.File(folder / "sweep.h5") as f:
        cls, status, pts = f["class"][()], f["status"][()], f["points"][:, 0]
    assert s["kind"] == "sweep" and s["axes"] == ["bu"] and len(s["rows"]) == len(pts)
    for i, row in enumerate(s["rows"]):
        assert row["bu"] == pts[i] and row["runs"] == cls.shape[1]
        assert row["flagged"] == int(np.count_nonzero(status[i]))
        for c in s["classes"]:
            k = int(np.sum(cls[i] == CLASS_CODES[c]))
            assert row[c]["count"] == k
            assert row[c]["fraction"] == pytest.approx(k / cls.shape[1])
            assert (row[c]["low"], row[c]["high"]) == pytest.approx(wilson_interval(k, cls.shape[1]))
        assert sum(row[c]["count"] for c in s["classes"]) == cls.shape[1]


def test_run_summary_counts_equal_class_and_formats_agree(stores, capsys):
    run_store, _, run_out, sweep_out = stores
    s = summary_json(run_store, capsys)
    with h5py.File(run_store) as f:
        cls = f["class"][()]
    assert s["kind"] == "run" and len(s["rows"]) == 1
    assert {c: s["rows"][0][c]["count"] for c in s["classes"]} == \
        {c: int(np.sum(cls == CLASS_CODES[c])) for c in s["classes"]}
    assert main(["summary", str(run_store), "--format", "csv"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert len(rows) == 1 and all(int(rows[0][c]) == s["rows"][0][c]["count"] for c in s["classes"])
    assert main(["summary", str(run_store)]) == 0
    table = capsys.readouterr().out
    assert table.strip() in run_out                       # run ends with the same table
    assert "flip" in sweep_out and "bu" in sweep_out      # and so does sweep


def test_summary_refuses_a_file_that_is_not_a_store(tmp_path, capsys):
    bad = tmp_path / "x.h5"
    bad.write_text("not hdf5")
    assert main(["summary", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err


def test_map_ends_with_the_table_of_its_round_stores(tmp_path, capsys):
    (tmp_path / "m.toml").write_text(SCENE + "[map]\nbu = [5.0, 50.0]\nstart_points = 2\nruns_per_point = 2\n"
                                     "max_points = 3\n")
    assert main(["map", str(tmp_path / "m.toml"), "--out", str(tmp_path / "map"), "--device", "cpu",
                 "--allow-flagged"]) == 0
    out = capsys.readouterr().out
    assert main(["summary", str(tmp_path / "map"), "--format", "json"]) == 0
    s = json.loads(capsys.readouterr().out)
    bus, counts = [], {}
    for store in sorted((tmp_path / "map").glob("round_*/sweep.h5")):
        with h5py.File(store) as f:
            for b, c in zip(f["points"][:, 0], f["class"][()]):
                bus.append(float(b))
                counts[float(b)] = {n: int(np.sum(c == CLASS_CODES[n])) for n in s["classes"]}
    assert s["kind"] == "map" and [r["bu"] for r in s["rows"]] == sorted(bus)
    assert all({n: r[n]["count"] for n in s["classes"]} == counts[r["bu"]] for r in s["rows"])
    assert main(["summary", str(tmp_path / "map")]) == 0
    assert capsys.readouterr().out.strip() in out
