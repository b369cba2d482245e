"""Throughput: filament-steps per second over solvers, N and batch sizes (same as ``warp-filament bench``).

    python benchmarks/throughput.py --device cuda --solver chain dense --n 30 --runs 1000 10000 100000 --steps 200

See warp_filament/benchmark.py for what is measured and the solver names (``SOLVERS``: chain,
chain-global, chain-unfused, dense).  Feeds docs/performance.md ("Solver: O(N) chain elimination
against dense LU", "Kernel variants and the default")."""
import sys

from warp_filament.benchmark import main

if __name__ == "__main__":
    sys.exit(main())
