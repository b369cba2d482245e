"""Markdown table of an Nsight Compute CSV (``--csv`` with sections, as bench/onchip_session.sh's
part ncu writes it): one column per profiled launch, the metrics that locate the bound.

    python bench/ncu_table.py docs/gpu/h100_s13/ncu_slim.csv [--ids 1 3 5]
"""
from __future__ import annotations

import argparse
import csv
import re

ROWS = [("Duration", "duration"), ("Registers Per Thread", "registers / thread"),
        ("Achieved Active Warps Per SM", "warps per SM (achieved)"),
        ("Executed Ipc Active", "IPC (active)"), ("Issue Slots Busy", "issue slots busy %"),
        ("Warp Cycles Per Issued Instruction", "cycles per issued instruction (per warp)"),
        ("sm__pipe_fp64_cycles_active.avg.pct_of_peak_sustained_active", "fp64 pipe %"),
        ("DRAM Throughput", "DRAM % of peak"), ("Memory Throughput", "memory throughput"),
        ("L2 Cache Throughput", "L2 %"), ("L1/TEX Cache Throughput", "L1 / shared %"),
        ("smsp__inst_executed.sum", "warp instructions")]
# warp states in cycles per issued instruction: ``--print-details all`` rows of WarpStateStats, or
# the raw metrics smsp__average_warps_issue_stalled_<reason>_per_issue_active.ratio
STALL = re.compile(r"Stall (.*)|smsp__average_warps_issue_stalled_(.*)_per_issue_active\.ratio")


def _num(m, name):
    return float(m[name][0].replace(",", "")) if name in m and m[name][0] not in ("", "n/a") else float("nan")


def _flops(m, p):
    """FLOP/s of precision p ('d' or 'f') and its share of the SM peak at the profiled clock: an FMA
    is 2 FLOP, the peak 64 (fp64) or 128 (fp32) FMA lanes per SM per cycle."""
    ops = sum(w * _num(m, f"sm__sass_thread_inst_executed_op_{p}{o}_pred_on.sum")
              for o, w in (("fma", 2), ("add", 1), ("mul", 1)))
    rate = ops / (_num(m, "Duration") * 1e-9)
    peak = _num(m, "# SMs") * (64 if p == "d" else 128) * 2 * _num(m, "SM Frequency")
    return f"{rate / 1e12:.2f} TFLOP/s ({100 * rate / peak:.1f} %)"


def _dram(m):
    """DRAM bytes read and written per second."""
    nbytes = _num(m, "dram__bytes_read.sum") + _num(m, "dram__bytes_write.sum")
    return f"{nbytes / (_num(m, 'Duration') * 1e-9) / 1e12:.2f} TB/s"


DERIVED = [("fp64 FLOP rate (share of peak)", lambda m: _flops(m, "d")),
           ("fp32 FLOP rate (share of peak)", lambda m: _flops(m, "f")),
           ("DRAM bytes read + written / s", _dram)]


def read(path):
    """{launch id: (kernel name, {metric name: (value, unit)})} of an ncu CSV (non-CSV lines skipped)."""
    with open(path) as f:
        lines = [ln for ln in f if ln.startswith('"')]
    out = {}
    for r in csv.DictReader(lines):
        k = out.setdefault(r["ID"], (r["Kernel Name"], {}))
        k[1][r["Metric Name"]] = (r["Metric Value"], r["Metric Unit"])
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv")
    p.add_argument("--ids", nargs="+", help="launch IDs to show (default: all)")
    p.add_argument("--stalls", type=int, default=6, help="largest stall reasons shown per launch")
    a = p.parse_args(argv)
    k = read(a.csv)
    ids = a.ids or list(k)
    print("| metric | " + " | ".join(f"{i}: {k[i][0].split('__locals__')[-1][:22]}" for i in ids) + " |")
    print("|---" * (len(ids) + 1) + "|")
    for name, label in ROWS:
        vals = [k[i][1].get(name, ("-", "")) for i in ids]
        if all(v[0] == "-" for v in vals):
            continue
        print(f"| {label} | " + " | ".join(f"{v} {u}".strip() for v, u in vals) + " |")
    for label, fn in DERIVED:
        print(f"| {label} | " + " | ".join(fn(k[i][1]) for i in ids) + " |")
    stalls = {i: sorted(((float(v.replace(",", "")), next(g for g in STALL.match(m).groups() if g))
                         for m, (v, _) in k[i][1].items() if STALL.match(m) and v not in ("", "n/a")),
                        reverse=True) for i in ids}
    if any(stalls.values()):
        print("| stalls (cycles per issued instruction) | " + " | ".join(
            ", ".join(f"{n} {v:.2f}" for v, n in stalls[i][:a.stalls]) for i in ids) + " |")


if __name__ == "__main__":
    main()
