"""Which kernel variant runs a batch: the measured choice by device, precision and N.

The variants (``Kernel.variant``):

    onchip    the chain's fused Newton iteration with a run's per-link factors in shared memory
              (CUDA; ``kernels/solvers/onchip.py``), float64 state with float32 linear algebra after
              the singular start (``Kernel.solve32``)
    global    the fused chain iteration in global memory (CUDA; three passes per iteration)
    unfused   the chain's separate passes (the CPU's fastest; the effects the fused sweep does not take)
    dense     LU with partial pivoting (``Numerics.solver = "dense"``: the reference, contact)

``auto`` picks, on CUDA, ``onchip`` where a block of at least ONCHIP_MIN_BLOCK runs fits the shared
memory (N <= 100 at float64 and float32) and ``global`` elsewhere; on the CPU ``unfused``.  The
table comes from the side-by-side measurement of the candidates on one H100 (N = 10, 30, 100, 200,
batch 1e5: docs/gpu/h100_candidates/final_n_*.json; docs/performance.md, "Kernel variants and the
default"); ``tests/test_variants.py`` checks it against that JSON.
"""
from __future__ import annotations

from . import effects
from . import kernels as K

VARIANTS = ("auto", "onchip", "global", "unfused")
ONCHIP_MIN_BLOCK = 96        # on-chip only where a block holds this many runs (N <= 100): measured winner


def onchip_fits(n: int, precision: str) -> bool:
    """Whether the on-chip kernel's block at N = n holds ONCHIP_MIN_BLOCK runs or more."""
    return K.onchip_block(n, precision) >= ONCHIP_MIN_BLOCK


def choose(variant: str, *, device: str, n: int, precision: str, solver: str, on: dict) -> str:
    """The variant that runs: ``variant`` unless "auto" (the table above), never a fused one for a
    batch the fused sweep cannot take (``effects.fusable``), "dense" for the dense solver.
    on: effect switch -> bool."""
    if solver == "dense":
        return "dense"
    if not effects.fusable(solver, on):
        return "unfused"
    if variant != "auto":
        return variant
    if not device.startswith("cuda"):
        return "unfused"
    return "onchip" if onchip_fits(n, precision) else "global"


def build_keywords(name: str, solve32: bool) -> dict:
    """``kernels.build`` keywords of a chosen variant: fused, storage and solve_precision."""
    if name == "onchip":
        return dict(fused=True, storage="shared", **({"solve_precision": "float32"} if solve32 else {}))
    return dict(fused=name == "global", storage="global")
