"""Sweeps on Dask distributed workers (CPU device): the merged store is bit for bit the single-process
one, also after a worker is SIGKILLed mid-sweep and after the client is SIGKILLed and the same
command resumes; a batch that fails in a worker, or whose workers all die, fails the sweep with one
line; map takes the same options; without them dask is not imported."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

try:
    import distributed  # noqa: F401
    import psutil
except ImportError:
    pytest.skip("dask distributed is not installed (pip install '.[cluster]'): no distributed sweeps to test",
                allow_module_level=True)

import warp_filament
from warp_filament import cluster
from warp_filament.scene import SceneError
from warp_filament.sweep import load_sweep, run_sweep

# The kernel variant of tests/test_sweep.py (N = 10, no clamp, forces on): compiled once per machine.
SWEEP = """
[filament]
n_segments = 10
[initial]
seed = 2
[integrator]
uniform_steps = 4800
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
N_BATCHES = -(-32 // 3)
ROOT = str(Path(warp_filament.__file__).resolve().parent.parent)
ENV = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}


def spec(tmp_path, batch):
    p = tmp_path / f"s{batch}.toml"
    p.write_text(SWEEP.replace("BATCH", str(batch)))
    return p


from warp_filament.store import fingerprint as datasets  # noqa: E402  (every dataset, bit for bit)


def assert_identical(got_path, ref):
    got = datasets(got_path)
    assert sorted(got) == sorted(ref)
    for k in ref:
        assert got[k] == ref[k], f"dataset /{k} differs from the single-process store"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The single-process store of the sweep, all 32 runs in one batch (the workers use batches of 3,
    so the comparison also covers batch size and worker count)."""
    tmp = tmp_path_factory.mktemp("ref")
    path = run_sweep(load_sweep(spec(tmp, 32)), tmp / "ref", device="cpu", stream=open(os.devnull, "w"))
    d = datasets(path)
    with h5py.File(path) as f:
        assert np.all(f["status"][()] == 0) and f["q"].shape[:2] == (8, 4)
    return d


def cli(tmp_path, out, device="cpu"):
    """The sweep command on a local cluster of 2 workers (CPU workers also where a GPU is present)."""
    return [sys.executable, "-m", "warp_filament.cli", "sweep", str(spec(tmp_path, 3)), "--out", str(out),
            "--workers", "2", "--device", device]


def batch_files(out):
    d = out / "batches"
    return sorted(d.glob("batch_*.h5")) if d.exists() else []


def wait_for_batches(proc, out, n, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if len(batch_files(out)) >= n:
            return
        time.sleep(0.01)
    raise AssertionError(f"no {n} batch files within {timeout} s (exit {proc.poll()}): {proc.stderr.read()}")


def test_two_workers_give_the_single_process_store_bit_for_bit(tmp_path, reference):
    out = tmp_path / "w2"
    p = subprocess.run(cli(tmp_path, out), capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "local Dask cluster: 2 CPU workers" in p.stderr and "dashboard:" in p.stderr
    assert "32/32 runs" in p.stderr and "runs/s" in p.stderr and "Traceback" not in p.stderr
    assert "CUDA driver" not in p.stderr            # the workers' Warp is as quiet as the client's
    assert len(batch_files(out)) == N_BATCHES
    with h5py.File(out / "batches" / "batch_00000.h5") as f:
        assert f.attrs["device"] == "cpu"
    pids = set()
    for f in batch_files(out):
        with h5py.File(f) as h:
            pids.add(int(h.attrs["pid"]))
    assert os.getpid() not in pids and p.returncode == 0       # written by worker processes, not the client
    assert_identical(out / "sweep.h5", reference)


def test_worker_sigkilled_mid_sweep_loses_only_its_batch(tmp_path, reference):
    out = tmp_path / "wk"
    proc = subprocess.Popen(cli(tmp_path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        wait_for_batches(proc, out, 1)
        first = batch_files(out)[0]
        with h5py.File(first) as h:
            victim = int(h.attrs["pid"])          # a worker that has just taken its next batch
        time.sleep(0.05)                          # (its next batch is sent within milliseconds)
        before = {f.name: f.stat().st_ino for f in batch_files(out)}
        assert len(before) < N_BATCHES - 2, "the sweep ended before the kill: make the batches longer"
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert not psutil.pid_exists(victim) or psutil.Process(victim).status() == psutil.STATUS_ZOMBIE
    after = {f.name: f.stat().st_ino for f in batch_files(out)}
    assert len(after) == N_BATCHES
    assert all(after[k] == ino for k, ino in before.items()), "a batch written before the kill was redone"
    writers = set()
    for f in batch_files(out):
        with h5py.File(f) as h:
            writers.add(int(h.attrs["pid"]))
    assert len(writers) >= 2 and "32/32 runs" in stderr
    assert "1 batch lost its worker mid-run and ran again on another" in stderr, stderr
    assert_identical(out / "sweep.h5", reference)


def test_a_batch_whose_workers_all_die_fails_the_sweep_in_one_line(tmp_path):
    out = tmp_path / "kw"
    env = {**ENV, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}      # the first death is one too many
    proc = subprocess.Popen(cli(tmp_path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        wait_for_batches(proc, out, 1)
        with h5py.File(batch_files(out)[0]) as h:
            victim = int(h.attrs["pid"])
        time.sleep(0.05)
        os.kill(victim, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("warp-filament: error: batch ") and "1 worker died while running it" in last, stderr
    assert "allowed-failures = 0" in last and "Traceback" not in stderr
    assert 1 <= len(batch_files(out)) < N_BATCHES and not (out / "sweep.h5").exists()


def test_killed_client_resumes_bit_for_bit(tmp_path, reference):
    out = tmp_path / "kc"
    proc = subprocess.Popen(cli(tmp_path, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=ENV)
    try:
        wait_for_batches(proc, out, 2)
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    gone, alive = psutil.wait_procs(children, timeout=30)        # the workers exit with their client
    for c in alive:
        c.kill()
    assert not alive, f"worker processes outlived their client: {[c.pid for c in alive]}"
    before = {f.name: f.stat().st_ino for f in batch_files(out)}
    assert 2 <= len(before) < N_BATCHES and not (out / "sweep.h5").exists()
    p = subprocess.run(cli(tmp_path, out), capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 0, p.stderr
    after = {f.name: f.stat().st_ino for f in batch_files(out)}
    assert len(after) == N_BATCHES and all(after[k] == ino for k, ino in before.items())
    first = next(line for line in p.stderr.splitlines() if " runs/s" in line)
    assert int(first.split("/")[0]) > 3 * len(before) - 3       # the resumed run counts what was on disk
    assert_identical(out / "sweep.h5", reference)


def test_without_the_options_dask_is_not_imported(tmp_path):
    args = ["sweep", str(spec(tmp_path, 32)), "--out", str(tmp_path / "serial"), "--device", "cpu"]
    code = (f"import sys; from warp_filament.cli import main; rc = main({args!r}); assert rc == 0; "
            " print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "serial" / "sweep.h5").exists()


def test_bad_input_is_refused_before_the_workers_start(tmp_path):
    """The preflight on the client refuses a bad device: one line, exit 2, nothing written."""
    out = tmp_path / "bad"
    p = subprocess.run(cli(tmp_path, out, device="tpu"), capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "distributed" not in p.stderr, p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert last == "warp-filament: error: --device must be 'cpu' or 'cuda[:i]', got 'tpu'", last
    assert not batch_files(out) and not (out / "sweep.h5").exists()


def test_a_batch_failing_in_a_worker_is_one_line_naming_the_batch(tmp_path):
    """What a worker raises for a bad-input failure of its batch (the task, run in this process)."""
    sw = load_sweep(spec(tmp_path, 3))
    with pytest.raises(SceneError) as err:
        cluster.batch_task(sw.definition, sw.digest, 1, str(tmp_path / "bad"), "tpu")
    msg = str(err.value)
    assert msg.startswith("batch 1 (worker on ") and "\n" not in msg
    assert msg.endswith("device must be None, 'cpu', 'cuda' or 'cuda:i', got 'tpu'")
    assert not batch_files(tmp_path / "bad")


def test_local_workers_pin_one_gpu_each_or_use_the_cpu(monkeypatch):
    monkeypatch.setattr(cluster, "_visible_gpus", lambda: ["3", "5"])
    envs, desc = cluster.local_worker_envs("auto")
    assert [e["CUDA_VISIBLE_DEVICES"] for e in envs] == ["3", "5"]
    assert all(e[cluster.DEVICE_ENV] == "cuda:0" for e in envs) and desc.startswith("2 GPU workers")
    envs, _ = cluster.local_worker_envs(3, "cuda")
    assert [e["CUDA_VISIBLE_DEVICES"] for e in envs] == ["3", "5", "3"]
    envs, desc = cluster.local_worker_envs(2, "cpu")
    assert [e[cluster.DEVICE_ENV] for e in envs] == ["cpu", "cpu"] and desc == "2 CPU workers"
    monkeypatch.setattr(cluster, "_visible_gpus", lambda: [])
    envs, _ = cluster.local_worker_envs("auto")
    assert len(envs) == len(os.sched_getaffinity(0)) and envs[0][cluster.DEVICE_ENV] == "cpu"
    for bad in ("0", "-1", "two"):
        with pytest.raises(ValueError, match="--workers"):
            cluster.parse_workers(bad)


def test_map_on_two_workers_gives_the_serial_map(tmp_path):
    from warp_filament.mapping import load_map, run_map

    (tmp_path / "m.toml").write_text(
        "[filament]\nn_segments = 10\n[integrator]\nuniform_steps = 200\ngrowth_m = 8\n[output]\ntimes = 3\n"
        "[map]\nbu = [5.0, 500.0]\nstart_points = 3\nruns_per_point = 4\ntol_log10 = 0.5\nmax_points = 6\n"
        "batch_runs = 4\n")
    ref = run_map(load_map(tmp_path / "m.toml"), tmp_path / "serial", device="cpu", stream=open(os.devnull, "w"))
    p = subprocess.run([sys.executable, "-m", "warp_filament.cli", "map", str(tmp_path / "m.toml"), "--out",
                        str(tmp_path / "w2"), "--workers", "2", "--device", "cpu"],
                       capture_output=True, text=True, env=ENV, timeout=300)
    # (this grid flagged runs at Bu 500 with predictor_extra = 0, none with 1)
    assert p.returncode == (3 if ref["flagged"] else 0), p.stderr
    assert "local Dask cluster: 2 CPU workers" in p.stderr and "12/12 runs" in p.stderr
    assert (tmp_path / "w2" / "map.json").read_text() == (tmp_path / "serial" / "map.json").read_text()
    assert len(ref["points"]) == 3
