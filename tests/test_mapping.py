"""Adaptive coexistence mapping: the refinement brackets known boundaries to the tolerance."""
import json
import math
import subprocess
import sys

import h5py
import numpy as np

from warp_filament.mapping import MapSpec, present, run_map


def fake(bus, rnd):
    """Flip below 2, flip+loop in [2, 3), loop to 300, loop+knot above (fractions of 4 classes)."""
    out = {}
    for b in bus:
        if b < 2:
            f = [1, 0, 0, 0]
        elif b < 3:
            f = [0.4, 0.6, 0, 0]
        elif b < 300:
            f = [0, 1, 0, 0]
        else:
            f = [0, 0.5, 0.5, 0]
        out[b] = np.array(f, float)
    return out


def test_refinement_brackets_every_boundary_to_tolerance(tmp_path):
    spec = MapSpec(scene={}, bu_lo=0.5, bu_hi=1e4, start_points=6, tol_log10=0.02, max_points=200)
    res = run_map(spec, tmp_path, evaluate=fake, stream=open("/dev/null", "w"))
    assert res["converged"]
    found = {(b["class"], b["event"]): b for b in res["boundaries"]}
    for key, true in [((1, "appears"), 2.0), ((0, "disappears"), 3.0), ((2, "appears"), 300.0)]:
        b = found[key]
        assert b["bu_lo"] < true <= b["bu_hi"] and math.log10(b["bu_hi"] / b["bu_lo"]) <= 0.02
    assert len(res["coexistence"]) == 2
    assert len(res["points"]) < 60          # refinement is local, not a fine global grid


def test_present_ignores_unsettled():
    assert present(np.array([0.9, 0.04, 0.0, 0.5]), 0.05) == frozenset({0})


def test_map_cli_runs_the_engine(tmp_path):
    (tmp_path / "m.toml").write_text(
        "[filament]\nn_segments = 10\n[integrator]\nuniform_steps = 600\ngrowth_m = 8\n[output]\ntimes = 3\n"
        "[map]\nbu = [5.0, 50.0]\nstart_points = 3\nruns_per_point = 4\ntol_log10 = 0.5\nmax_points = 6\n")
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "map", str(tmp_path / "m.toml"), "--out",
                        str(tmp_path / "o"), "--device", "cpu"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "map.json").exists() and "map.json" in p.stdout
    assert json.loads((tmp_path / "o" / "map.json").read_text())["flagged"] == 0


def test_map_exits_3_when_runs_were_flagged(tmp_path):
    """Too few steps for Bu = 500 at N = 10 flags runs (Newton fails): exit 3, map.json still written,
    the count in it equals the non-zero /status of the round stores; --allow-flagged gives 0."""
    (tmp_path / "m.toml").write_text(
        "[filament]\nn_segments = 10\n[integrator]\nuniform_steps = 20\ngrowth_m = 2\nmax_newton = 2\n[output]\ntimes = 3\n"
        "[map]\nbu = [5.0, 500.0]\nstart_points = 2\nruns_per_point = 3\ntol_log10 = 2.0\nmax_points = 2\n")
    cmd = [sys.executable, "-m", "warp_filament.cli", "map", str(tmp_path / "m.toml"), "--out", str(tmp_path / "o"),
           "--device", "cpu"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    res = json.loads((tmp_path / "o" / "map.json").read_text())
    bad = sum(int(np.count_nonzero(h5py.File(f, "r")["status"][()])) for f in (tmp_path / "o").glob("round_*/sweep.h5"))
    assert bad > 0 and res["flagged"] == bad
    assert p.returncode == 3 and "flagged" in p.stdout, p.stderr
    assert subprocess.run(cmd + ["--allow-flagged"], capture_output=True, text=True).returncode == 0
