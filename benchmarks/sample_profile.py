"""Sampling profile of a Python command that may be killed by a timeout: a thread samples the main
thread's stack every --interval seconds and rewrites --out with the most frequent frames so far.

    python3 benchmarks/sample_profile.py --out prof.txt -- -m warp_filament.cli sweep S.toml --out DIR
A tool for profiling, not a docs table.
"""
import argparse
import collections
import runpy
import sys
import threading
import time
import traceback


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="profile.txt")
    p.add_argument("--interval", type=float, default=0.2)
    p.add_argument("command", nargs=argparse.REMAINDER, help="-- then a script and its arguments, or -m MODULE ...")
    a = p.parse_args()
    out, interval = a.out, a.interval
    argv = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not argv:
        p.error("no command after --")
    main_id = threading.get_ident()
    lines, stacks, t0 = collections.Counter(), collections.Counter(), time.time()

    def sample():
        n = 0
        while True:
            time.sleep(interval)
            f = sys._current_frames().get(main_id)
            if f is None:
                continue
            st = traceback.extract_stack(f)
            n += 1
            for fr in {(s.filename, s.lineno, s.name) for s in st}:
                lines[fr] += 1
            stacks[" <- ".join(f"{s.name}:{s.lineno}" for s in reversed(st[-6:]))] += 1
            if n % 25 == 0:
                with open(out, "w") as fh:
                    fh.write(f"{n} samples, {time.time() - t0:.1f} s\n")
                    for (fn, ln, name), c in lines.most_common(40):
                        fh.write(f"{c * interval:8.1f} s  {name} {fn}:{ln}\n")
                    fh.write("\ntop stacks\n")
                    for s, c in stacks.most_common(15):
                        fh.write(f"{c * interval:8.1f} s  {s}\n")

    threading.Thread(target=sample, daemon=True).start()
    if argv[0] == "-m":
        sys.argv = [argv[1]] + argv[2:]
        runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
    else:
        sys.argv = argv
        runpy.run_path(argv[0], run_name="__main__")


if __name__ == "__main__":
    main()
