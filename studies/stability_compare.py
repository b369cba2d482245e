"""CPU and GPU stability tables side by side: the case tables written by studies/stability.py
on each device, merged by case name.

    python studies/stability_compare.py docs/stability.md docs/gpu/fused/h100_stability.md

Feeds docs/stability.md ("CPU and GPU side by side").
"""
from __future__ import annotations

import argparse


def cases(path):
    """{case: (outcome, constraint, energy)} from the first '| case |' table of a stability.md."""
    rows, on = {}, False
    for line in open(path):
        if line.startswith("| case |"):
            on = True
            continue
        if on and line.startswith("|---"):
            continue
        if on and not line.startswith("|"):
            break
        if on:
            c = [x.strip() for x in line.strip().strip("|").split("|")]
            outcome = "held" if c[2] == "held" else c[2].split(":")[0].replace("(", "")
            rows[c[0]] = (outcome, c[3], c[4].split(" (")[0])
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cpu", help="stability.md written on the CPU device")
    p.add_argument("gpu", help="stability.md written on a CUDA device")
    a = p.parse_args(argv)
    cpu, gpu = cases(a.cpu), cases(a.gpu)
    print("| case | CPU outcome | CPU constraint [L] | CPU energy | GPU outcome | GPU constraint [L] | GPU energy |")
    print("|---|---|---|---|---|---|---|")
    for name, (o, c, e) in cpu.items():
        g = gpu.get(name, ("not run", "", ""))
        print(f"| {name} | {o} | {c} | {e} | {g[0]} | {g[1]} | {g[2]} |")


if __name__ == "__main__":
    main()
