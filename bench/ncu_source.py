"""Where the warps of one kernel wait, by loop: a Nsight Compute source-page CSV (``ncu --section
SourceCounters --section WarpStateStats --page source --print-source sass --csv``, as
``bench/gpu_session.sh srcncu`` writes it) summarised per innermost loop of at least --min
instructions (found from the backward branches), as shares of all warp stall samples of the kernel,
split by stall reason; then the instructions with the most samples.

    python3 bench/ncu_source.py docs/gpu/h200_s15/ncu_src_unconditional.csv.xz --labels predictor backward update
"""
from __future__ import annotations

import argparse
import csv
import lzma
import re

REASONS = ("long_sb", "wait", "selected", "not_selected", "short_sb", "dispatch", "math", "branch_resolving")


def kernels(path):
    """[(kernel name, [row dict])] of the CSV (xz or plain)."""
    text = (lzma.open if path.endswith(".xz") else open)(path, "rt").read().splitlines()
    out, hdr = [], None
    for line in text:
        if line.startswith('"Kernel Name"'):
            out.append((line.split(",")[1].strip('"'), []))
            hdr = None
        elif out and line.startswith('"Address"'):
            hdr = next(csv.reader([line]))
        elif out and hdr and line.startswith('"'):
            row = next(csv.reader([line]))
            if len(row) == len(hdr):
                out[-1][1].append(dict(zip(hdr, row)))
    return out


def num(x):
    try:
        return float(x.replace(",", ""))
    except ValueError:
        return 0.0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("csv")
    p.add_argument("--kernel", type=int, default=None, help="index of the kernel (default: most samples)")
    p.add_argument("--labels", nargs="*", default=[], help="names of the innermost loops, in address order")
    p.add_argument("--min", type=int, default=200, help="smallest loop (instructions) reported")
    p.add_argument("--top", type=int, default=8)
    a = p.parse_args(argv)
    ks = kernels(a.csv)
    samples = [sum(num(r["Warp Stall Sampling (All Samples)"]) for r in rows) for _, rows in ks]
    name, rows = ks[a.kernel if a.kernel is not None else samples.index(max(samples))]
    addr = [int(r["Address"], 16) for r in rows]
    tot = sum(num(r["Warp Stall Sampling (All Samples)"]) for r in rows)
    loops = []
    for x, r in zip(addr, rows):
        m = re.search(r"BRA\s+0x([0-9a-f]+)", r["Source"])
        if m and int(m.group(1), 16) < x:
            loops.append((int(m.group(1), 16), x))
    inner = sorted(lo for lo in loops if (lo[1] - lo[0]) // 16 + 1 >= a.min
                   and not any(o != lo and lo[0] <= o[0] and o[1] <= lo[1] and (o[1] - o[0]) // 16 + 1 >= a.min
                               for o in loops))
    print(f"{name}: {len(rows)} instructions, {tot:.0f} stall samples")
    print("| region | instructions | samples | " + " | ".join(REASONS) + " |")
    print("|---" * (3 + len(REASONS)) + "|")
    regions = [(a.labels[i] if i < len(a.labels) else f"loop {i}", lo, hi) for i, (lo, hi) in enumerate(inner)]
    for label, lo, hi in regions + [("kernel", addr[0], addr[-1])]:
        sel = [r for x, r in zip(addr, rows) if lo <= x <= hi]
        share = sum(num(r["Warp Stall Sampling (All Samples)"]) for r in sel) / tot
        parts = [sum(num(r["stall_" + k]) for r in sel) / tot for k in REASONS]
        print(f"| {label} | {len(sel)} | {share:.1%} | " + " | ".join(f"{v:.1%}" for v in parts) + " |")
    print("top instructions (offset in the kernel, share of samples, the largest reason):")
    top = sorted(zip(addr, rows), key=lambda t: -num(t[1]["Warp Stall Sampling (All Samples)"]))[:a.top]
    for x, r in top:
        why = max(REASONS, key=lambda k: num(r["stall_" + k]))
        share = num(r["Warp Stall Sampling (All Samples)"]) / tot
        print(f"  {x - addr[0]:#07x} {share:6.2%} {why:13s} {r['Source'].strip()[:56]}")


if __name__ == "__main__":
    main()
