"""The merged sweep store is streamed: the client's peak memory does not grow with the sweep."""
import io
import tracemalloc
from types import SimpleNamespace

import h5py
import numpy as np

from warp_filament.store import record_nodes, verify
from warp_filament.sweep import _batches, _write_batch, assemble, batch_path, sweep_from_dict


def synthetic_sweep(out, runs_per_point, batch=500, n=8, times=3, points=4):
    """A sweep and its batch files of random records (no engine run): the merge step alone."""
    sw = sweep_from_dict({"filament": {"n_segments": n}, "output": {"times": times},
                          "sweep": {"runs_per_point": runs_per_point, "batch_runs": batch,
                                    "axes": {"bu": {"log": [1.0, 100.0, points]}}}})
    rng = np.random.default_rng(runs_per_point)
    for b, pi, ri in _batches(sw):
        m = len(pi)
        r = SimpleNamespace(tau=np.linspace(0.0, 1.0, times), q=rng.normal(0.0, 0.3, (m, times, n + 2)),
                            forces=rng.normal(size=(m, times, 4)), status=np.zeros(m, dtype=np.int32),
                            newton_max=np.full(m, 3, dtype=np.int32), device="cpu", wall_s=0.0,
                            info={"steps_total": 1}, settle_q=rng.normal(0.0, 0.3, (m, n + 2)), settle_tau=0.98)
        _write_batch(batch_path(out, b), pi, ri, r, sw.digest)
    return sw


def peak_of_assembly(sw, out):
    tracemalloc.start()
    path = assemble(sw, out, 1e-18)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return path, peak


def test_merged_store_memory_is_bounded_while_the_sweep_grows_tenfold(tmp_path, monkeypatch):
    from warp_filament import store

    monkeypatch.setattr(store, "CHECKSUM_BLOCK", 1 << 16)   # 64 kB read at a time (default 32 MB)
    small, big = tmp_path / "small", tmp_path / "big"
    sw1 = synthetic_sweep(small, 250)                       # 1000 runs, 2 batches
    sw10 = synthetic_sweep(big, 2500)                       # 10 000 runs, 20 batches
    path1, peak1 = peak_of_assembly(sw1, small)
    path10, peak10 = peak_of_assembly(sw10, big)
    records10 = 10_000 * 3 * (8 + 2 + 4 + 2 * 9) * 8        # bytes of /q, /forces and /nodes of the big sweep
    assert peak10 < 1.5 * peak1, (peak1, peak10)            # one batch at a time, not the sweep
    print(f"assembly peaks: {peak1 / 1e6:.2f} MB (1000 runs), {peak10 / 1e6:.2f} MB (10 000 runs)")
    assert peak10 < 0.5 * records10, (peak10, records10)
    for path, sw, out in ((path1, sw1, small), (path10, sw10, big)):
        assert verify(path) is None
        with h5py.File(path) as h:                          # every batch landed where it belongs
            q, cls = h["q"], h["class"][()]
            assert q.chunks is not None and q.shape == (4, sw.runs_per_point, 3, 10)
            assert np.all(h["status"][()] == 0) and np.all(cls >= 0)
            for b, pi, ri in _batches(sw):
                with h5py.File(batch_path(out, b)) as hb:
                    np.testing.assert_array_equal(q[pi[0], ri[0]], hb["q"][0])
                    np.testing.assert_array_equal(q[pi[-1], ri[-1]], hb["q"][-1])
                    np.testing.assert_array_equal(h["nodes"][pi[-1], ri[-1]], record_nodes(hb["q"][-1:])[0])
            assert h["nodes"].chunks is not None and h["nodes"].shape == (4, sw.runs_per_point, 3, 9, 2)


def test_records_are_hashed_as_written_not_read_back(tmp_path, monkeypatch):
    """The merged store's per-run datasets get their sha256 while they are written (batches arrive
    in C order): the digests equal a read-back ``checksum`` of each dataset, and the merge reads back
    only the small datasets."""
    from warp_filament import store

    sw = synthetic_sweep(tmp_path, 300, batch=250)          # 1200 runs, 5 batches straddling points
    read_back = []
    real = store.checksum
    monkeypatch.setattr(store, "checksum", lambda data: read_back.append(getattr(data, "name", "?")) or real(data))
    path = assemble(sw, tmp_path, 1e-18)
    assert not {"/q", "/nodes", "/forces", "/status", "/newton_max", "/class"} & set(read_back), read_back
    with h5py.File(path) as h:
        for name in ("q", "nodes", "forces", "status", "newton_max", "class"):
            assert h[name].attrs["sha256"] == real(h[name]), name
    assert verify(path) is None


def test_merge_does_not_depend_on_block_size_threads_or_source(tmp_path, monkeypatch):
    """The merged store is the same bits whether its batches are classified in blocks of 7 runs by
    3 threads or in blocks of 1024 by one, and whether a run_sweep merges them from memory or
    ``assemble`` from the batch files; a point's records fill whole chunks, as few as CHUNK_BYTES
    allows."""
    import shutil

    from warp_filament import merge
    from warp_filament.store import compare
    from warp_filament.sweep import run_sweep

    sw = synthetic_sweep(tmp_path, 250, batch=300)          # 1000 runs, 4 batches straddling points
    monkeypatch.setattr(merge, "CHUNK_BYTES", 240 * 100)     # 100 runs of /q (3 records x 10) a chunk
    monkeypatch.setattr(merge, "WORKERS", 1)
    monkeypatch.setattr(merge, "BLOCK_RUNS", 1024)
    shutil.copy(assemble(sw, tmp_path, 1e-18), tmp_path / "one.h5")
    monkeypatch.setattr(merge, "WORKERS", 3)
    monkeypatch.setattr(merge, "BLOCK_RUNS", 7)
    assert compare(assemble(sw, tmp_path, 1e-18), tmp_path / "one.h5") == []
    with h5py.File(tmp_path / "one.h5") as h:
        rows, most = h["q"].chunks[1], 100
        k = -(-250 // rows)                                    # chunks a point's 250 runs fill
        assert rows <= most and k == -(-250 // most) and rows * k - 250 < k, rows   # 3, evenly filled

    real = sweep_from_dict({"filament": {"n_segments": 6}, "initial": {"seed": 3},
                            "integrator": {"uniform_steps": 200, "growth_m": 8}, "output": {"times": 5},
                            "sweep": {"runs_per_point": 3, "batch_runs": 4, "axes": {"bu": [40.0, 50.0, 60.0]}}})
    out = tmp_path / "real"
    shutil.copy(run_sweep(real, out, device="cpu", stream=io.StringIO()), tmp_path / "mem.h5")
    assert compare(assemble(real, out, real_first_step(real)), tmp_path / "mem.h5") == []


def real_first_step(sw):
    from warp_filament.sweep import _sweep_plan

    return _sweep_plan(sw)[0]
