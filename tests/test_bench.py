"""The bench's CUDA-vs-CPU check completed elsewhere (``warp-filament bench --finish-check``): a row
that keeps its CUDA records and start gets the CPU half on the CPU device, and the difference it
reports is the records' (CPU device standing in for the GPU node)."""
import json

import numpy as np
import pytest

from warp_filament import benchmark as B


@pytest.mark.parametrize("dim", [2, 3])
def test_finish_check_completes_a_pending_cpu_check(tmp_path, dim):
    n, runs, kk = 8, 6, 3
    start = B.buckled(1, n, "cpu", "float64", "chain")
    x0, x1 = B._lift(dim, start, runs)
    r = B._run(dim, "chain", n, x0, x1, steps=20, precision="float64", test=None, pex=None, bd=0, s32="auto", dev="cpu")
    row = B._row(r, dim, "stand-in", "chain", runs, n, "float64", "auto")
    rec = np.array(r.nodes if dim == 3 else r.q)[:kk]
    rec[1, -1, 1] += 1e-7                                   # a difference the check must report
    row["check_cpu_pending"] = dict(runs=kk, batch=runs, steps=20, test=None, pex=None,
                                    start=[start[0].tolist(), start[1].tolist()], cuda=rec.tolist())
    path = tmp_path / "bench.json"
    path.write_text(json.dumps([row]))
    assert B.main(["--finish-check", str(path)]) == 0
    done = json.loads(path.read_text())[0]
    assert "check_cpu_pending" not in done and done["check_cpu_runs"] == kk and done["failed_cpu"] == 0
    assert done["max_diff_vs_cpu"] == pytest.approx(1e-7, rel=1e-6)
