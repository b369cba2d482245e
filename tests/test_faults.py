"""Fault injection (issue 15): kill the CLI (SIGKILL, at named write points and at random moments) and
truncate or corrupt its files during a run, a sweep and the sweep's assembly; running the same
command again must give the uninterrupted result bit for bit (every dataset), report a damaged batch
by name, and leave no temporary file.

WARP_FILAMENT_FAULT_RANDOM (default 3) random-moment kills per command; with
WARP_FILAMENT_CONTRACT_REPORT=FILE the counts are added to FILE (docs/stability.md)."""
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from warp_filament import store
from warp_filament.cli import main

ROOT = Path(__file__).resolve().parents[1]
RANDOM = int(os.environ.get("WARP_FILAMENT_FAULT_RANDOM", "3"))
COUNTS = {}
SCENE = ("[filament]\nn_segments = 6\n[drive]\nbu = 50.0\n[ensemble]\nruns = 6\n[initial]\nseed = 3\n"
         "[integrator]\nuniform_steps = 200\ngrowth_m = 8\n[output]\ntimes = 5\n")
SWEEP = SCENE.replace("[ensemble]\nruns = 6\n", "") + \
    "[sweep]\nruns_per_point = 3\nbatch_runs = 2\n[sweep.axes]\nbu = [40.0, 50.0, 60.0]\n"   # 5 batches


def count(kind, n=1):
    c = COUNTS.setdefault(kind, {"tried": 0, "violations": 0})
    c["tried"] += n


def cmd(*args):
    return [sys.executable, "-m", "warp_filament.cli", *map(str, args), "--device", "cpu"]


def env(fault=None):
    e = {**os.environ, "PYTHONPATH": str(ROOT)}
    e.pop("WARP_FILAMENT_FAULT", None)
    if fault:
        e["WARP_FILAMENT_FAULT"] = fault
    return e


def quiet_main(*args):
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        rc = main([*map(str, args), "--device", "cpu"])
    return rc, err.getvalue()


def same(a, b):
    da, db = store.datasets(a), store.datasets(b)
    assert set(da) == set(db), (set(da) ^ set(db))
    for k in da:
        x, y = np.asarray(da[k]), np.asarray(db[k])
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"), k


def no_partials(folder):
    assert not list(Path(folder).rglob("*.partial")), list(Path(folder).rglob("*.partial"))


def damage(path, rng):
    """Truncate to a random length, or flip one random byte inside a random dataset's stored data
    (seeded)."""
    import h5py

    data = bytearray(Path(path).read_bytes())
    if rng.random() < 0.6:
        Path(path).write_bytes(bytes(data[: int(rng.integers(0, len(data)))]))
        return "truncated"
    spans = []
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, o: spans.append((o.id.get_offset(), o.id.get_storage_size()))
                     if isinstance(o, h5py.Dataset) and o.id.get_offset() is not None and o.id.get_storage_size()
                     else None)
    off, size = spans[int(rng.integers(len(spans)))]
    data[off + int(rng.integers(size))] ^= 0xFF
    Path(path).write_bytes(bytes(data))
    return "flipped"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    (d / "s.toml").write_text(SCENE)
    (d / "w.toml").write_text(SWEEP)
    assert quiet_main("run", d / "s.toml", "--out", d / "ref.h5", "--allow-flagged")[0] == 0
    assert quiet_main("sweep", d / "w.toml", "--out", d / "ref")[0] == 0
    return d


def test_run_killed_or_truncated_resumes_bit_for_bit(files, tmp_path):
    ref = files / "ref.h5"
    rng = np.random.default_rng(1)
    for fault in ("store:written", "store:renamed"):
        out = tmp_path / f"{fault.replace(':', '_')}.h5"
        p = subprocess.run(cmd("run", files / "s.toml", "--out", out), env=env(fault), capture_output=True)
        assert p.returncode == -signal.SIGKILL
        if fault == "store:written":
            assert not out.exists()                       # killed before the rename: no store at all
        else:
            assert store.verify(out) is None              # after it: complete
        rc, err = quiet_main("run", files / "s.toml", "--out", out, "--overwrite", "--allow-flagged")
        assert rc == 0, err
        same(out, ref)
        no_partials(tmp_path)
        count("run: SIGKILL at a write point")
    for k in range(RANDOM):
        out = tmp_path / f"rand{k}.h5"
        p = subprocess.Popen(cmd("run", files / "s.toml", "--out", out), env=env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.5, 3.0))
        p.send_signal(signal.SIGKILL)
        p.wait()
        if out.exists():
            assert store.verify(out) is None
        assert quiet_main("run", files / "s.toml", "--out", out, "--overwrite", "--allow-flagged")[0] == 0
        same(out, ref)
        no_partials(tmp_path)
        count("run: SIGKILL at a random moment")
    for k in range(3):
        out = tmp_path / f"trunc{k}.h5"
        out.write_bytes(ref.read_bytes())
        damage(out, rng)
        assert store.verify(out) is not None              # the damage is detected
        rc, err = quiet_main("run", files / "s.toml", "--out", out)
        assert rc == 2 and "exists" in err
        assert quiet_main("run", files / "s.toml", "--out", out, "--overwrite", "--allow-flagged")[0] == 0
        same(out, ref)
        count("run: store truncated or a byte flipped")


def test_sweep_killed_at_write_points_resumes_bit_for_bit(files, tmp_path):
    ref = files / "ref" / "sweep.h5"
    points = [f"batch:written@{k}" for k in (1, 3)] + [f"batch:renamed@{k}" for k in (2, 5)] + \
        ["assemble:written", "assemble:renamed"]
    for fault in points:
        out = tmp_path / fault.replace(":", "_").replace("@", "_")
        p = subprocess.run(cmd("sweep", files / "w.toml", "--out", out), env=env(fault), capture_output=True)
        assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
        rc, err = quiet_main("sweep", files / "w.toml", "--out", out)
        assert rc == 0, err
        same(out / "sweep.h5", ref)
        assert store.verify(out / "sweep.h5") is None
        no_partials(out)
        count("sweep: SIGKILL at a write point (batch, assembly)")


def test_sweep_killed_at_random_moments_and_damaged_batches(files, tmp_path):
    ref = files / "ref" / "sweep.h5"
    rng = np.random.default_rng(2)
    out = tmp_path / "rand"
    for k in range(RANDOM):
        p = subprocess.Popen(cmd("sweep", files / "w.toml", "--out", out), env=env(), stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.5, 3.0))
        p.send_signal(signal.SIGKILL)
        p.wait()
        count("sweep: SIGKILL at a random moment")
    assert quiet_main("sweep", files / "w.toml", "--out", out)[0] == 0
    same(out / "sweep.h5", ref)
    no_partials(out)
    # damage batch files (truncate / flip a byte) and the merged store; the resume names each batch
    for k in range(4):
        victims = sorted(rng.choice(5, size=int(rng.integers(1, 3)), replace=False).tolist())
        for v in victims:
            damage(out / "batches" / f"batch_{v:05d}.h5", rng)
        if k % 2:
            damage(out / "sweep.h5", rng)
        rc, err = quiet_main("sweep", files / "w.toml", "--out", out)
        assert rc == 0, err
        for v in victims:
            assert f"batch_{v:05d}.h5: damaged" in err, err
        for v in set(range(5)) - set(victims):
            assert f"batch_{v:05d}.h5: damaged" not in err
        same(out / "sweep.h5", ref)
        no_partials(out)
        count("sweep: batch files truncated or a byte flipped (and the merged store)")


def test_zz_report():
    path = os.environ.get("WARP_FILAMENT_CONTRACT_REPORT")
    if path:
        old = json.loads(Path(path).read_text()) if Path(path).exists() else {}
        old.update(COUNTS)
        Path(path).write_text(json.dumps(old, indent=1))
