"""Warp kernels for a batch of N-link filaments, one thread per filament; the layout follows the model.

    terms/       one module per physical term: drag, elasticity, clamp, drive (and end constraint),
                 flow, thermal, contact; each a factory of ``wp.func``s giving its residual and
                 Jacobian contributions
    solvers/     one module per linear solver behind one interface (factor_rates, factor_step,
                 solve): dense_lu, chain (and its fused sweep), onchip (the chain on shared memory)
    newton.py    the BDF Newton step and the init / advance / record kernels
    builder.py   ``build``: composes the terms a batch switches on (registry:
                 ``warp_filament.effects``), one Warp module per variant
    params.py    the ``wp.struct`` parameter packs the kernels take
    context.py   the compile-time constants every factory closes over
"""
from .builder import build, factor_shape, variant_module
from .newton import STATUS_CROSSED, STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR
from .params import HISTORY, fill, packs
from .solvers.onchip import ONCHIP_BLOCKS, ONCHIP_SMEM_MAX, onchip_block, onchip_bytes

__all__ = ["build", "factor_shape", "variant_module", "STATUS_OK", "STATUS_NEWTON", "STATUS_NONFINITE",
           "STATUS_SINGULAR", "STATUS_CROSSED", "HISTORY", "packs", "fill", "ONCHIP_BLOCKS",
           "ONCHIP_SMEM_MAX", "onchip_block", "onchip_bytes"]
