"""Store layout, CLI, reproducibility and per-run fault isolation."""
import json
import subprocess
import sys
import textwrap

import h5py
import numpy as np

from conftest import noise_state
from warp_filament import Scene, run, store
from warp_filament.api import run_to_store
from warp_filament.engine import simulate
from warp_filament.options import Numerics, RunParams, SaveAt

SCENE = textwrap.dedent("""
    [filament]
    n_segments = 10
    [drive]
    bu = 20.0
    a = 0.25
    [clamp]
    c = 1.0
    [initial]
    seed = 4
    [ensemble]
    runs = 3
    [integrator]
    steps = 200
    growth_m = 8
    [output]
    times = 5
""")


def test_cli_writes_the_documented_store(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE)
    out = tmp_path / "r.h5"
    cmd = [sys.executable, "-m", "warp_filament.cli", "run", str(tmp_path / "s.toml"), "--out", str(out),
           "--device", "cpu"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    with h5py.File(out) as f:
        assert f["t"].shape == (5,) and f["q"].shape == (3, 5, 12) and f["forces"].shape == (3, 5, 4)
        np.testing.assert_allclose(f["t"][()], np.linspace(0, 0.9 / 20.0, 5), rtol=1e-12)
        assert list(f["status"][()]) == [0, 0, 0]
        assert f["scene"].attrs["bu"] == 20.0 and f["scene"].attrs["clamp"] == 1.0
        assert f.attrs["device"] == "cpu" and f.attrs["scheme"] == "bdf3"
        q0 = f["initial_q"][()]
        np.testing.assert_array_equal(f["q"][:, 0, :], q0)
        # classes and features, as in sweep stores: the classifier applied to the stored settle
        # state and final record
        from warp_filament.classify import CLASS_CODES, SETTLE_TAU, classify, settle_records
        assert f["settle_q"].shape == (3, 12) and f["settle_q"].attrs["tau"] == SETTLE_TAU
        cls, feats = classify(*settle_records(f["tau"][()], f["q"][()], f["settle_q"][()]), f["status"][()])
        np.testing.assert_array_equal(f["class"][()], cls)
        assert json.loads(f["class"].attrs["codes"]) == CLASS_CODES
        assert set(f["features"]) == set(feats)
        np.testing.assert_array_equal(f["features/crossings"][()], feats["crossings"])
    # a second run refuses to overwrite and leaves the store alone
    before = out.read_bytes()
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 2 and "exists" in p.stderr and out.read_bytes() == before


def test_runs_are_reproducible_run_by_run():
    """A run's result depends on (scene, seed, run index), not on the batch size."""
    base = dict(bu=20.0, n_segments=10, steps=200, growth_m=8, output_times=5, seed=9)
    r2 = run(Scene(runs=2, **base), device="cpu")
    r3 = run(Scene(runs=3, **base), device="cpu")
    np.testing.assert_array_equal(r2.q, r3.q[:2])
    np.testing.assert_array_equal(r2.forces, r3.forces[:2])


def test_a_failing_run_is_flagged_and_does_not_poison_its_neighbours():
    th, x1 = noise_state(n=10)
    straight = np.zeros_like(th)
    p = RunParams(20.0, 0.0, 0.0, 0.5, 0.045)
    kw = dict(numerics=Numerics(steps=200, growth_m=8, first_step=1e-19), save=SaveAt(times=5), device="cpu")
    both = simulate(np.concatenate([straight, th]), np.zeros((2, 2)), p, **kw)
    alone = simulate(th, x1, p, **kw)
    assert both.status[0] != 0 and both.status[1] == 0
    assert np.all(np.isnan(both.q[0, 1:]))
    np.testing.assert_array_equal(both.q[1], alone.q[0])


def test_store_roundtrip(tmp_path):
    sc = Scene(bu=5.0, n_segments=8, runs=2, steps=100, growth_m=4, output_times=3)
    result, path = run_to_store(sc, tmp_path / "x.h5", device="cpu")
    d = store.read(path)
    np.testing.assert_array_equal(d["q"], result.q)
    assert d["scene"]["n_segments"] == 8 and d["status_message"][0] in (b"ok", "ok")


def test_rerun_reproduces_a_store_from_the_store_alone(tmp_path):
    sc = Scene(bu=20.0, n_segments=10, runs=2, steps=200, growth_m=8, output_times=5, seed=11, clamp=2.0)
    _, path = run_to_store(sc, tmp_path / "a.h5", device="cpu")
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "rerun", str(path), "--out",
                        str(tmp_path / "b.h5"), "--device", "cpu"], capture_output=True, text=True)
    assert p.returncode == 0 and "identical" in p.stdout, p.stdout + p.stderr
    a, b = store.read(path), store.read(tmp_path / "b.h5")
    np.testing.assert_array_equal(a["q"], b["q"])
    np.testing.assert_array_equal(a["forces"], b["forces"])


def test_bench_subcommand_reports_throughput(tmp_path, capsys):
    """``warp-filament bench`` runs a small batch and writes one JSON row per (solver, N, batch)."""
    import json

    from warp_filament.cli import main

    out = tmp_path / "thr.json"
    assert main(["bench", "--device", "cpu", "--solver", "chain", "--runs", "2", "4", "--steps", "20",
                 "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [(r["solver"], r["runs"]) for r in rows] == [("chain", 2), ("chain", 4)]
    for r in rows:
        assert r["failed"] == 0 and r["steps"] >= 20 and r["filament_steps_per_s"] > 0


def test_bench_solver_names_run_their_variants(tmp_path, capsys):
    """The bench's solver names (``benchmark.SOLVERS``: chain, chain-global, chain-unfused, dense) run
    the kernel variant each names (CPU device: chain is the engine's choice, separate passes); a
    retired name (chain-onchip) is refused with exit status 2."""
    import json

    import pytest

    from warp_filament.benchmark import SOLVERS
    from warp_filament.cli import main

    assert list(SOLVERS) == ["chain", "chain-global", "chain-unfused", "dense"]
    out = tmp_path / "thr.json"
    assert main(["bench", "--device", "cpu", "--solver", *SOLVERS, "--n", "6", "--runs", "2", "--steps", "20",
                 "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert {r["solver"]: r["variant"] for r in rows} == {"chain": "unfused", "chain-global": "global",
                                                         "chain-unfused": "unfused", "dense": "dense"}
    assert all(r["failed"] == 0 for r in rows)
    with pytest.raises(SystemExit) as e:
        main(["bench", "--device", "cpu", "--solver", "chain-onchip", "--runs", "2", "--steps", "20"])
    assert e.value.code == 2
