"""The ends of the 3D rod (docs/model3d.md): a dead couple +-M e_x at the two ends (``moment``,
free twist only) and held twist (``held``: omega . t = 0 on the end links, kept by the reaction
twisting moments mu_0 t_1 and mu_N t_N, two more unknowns).  E_b / L units."""
from types import SimpleNamespace

import warp as wp


def make_ends(c, drag) -> SimpleNamespace:
    """drag: the link drag's namespace (its d t, d omega blocks)."""
    S, V3, MOD = c.S, c.V3, c.MOD
    zero = c.zero
    MOMENT, HELD = c.moment, c.held
    unknown_blocks = drag.unknown_blocks

    @wp.func(module=MOD)
    def distal_couple(em: S, mun: S, tn: V3):
        """The couple on the distal link N: M e_x and the reaction mu_N t_N."""
        st = V3(zero, zero, zero)
        if wp.static(MOMENT):
            st = V3(em, zero, zero)
        if wp.static(HELD):
            st = st + mun * tn
        return st

    @wp.func(module=MOD)
    def proximal_couple(em: S, mu0: S, t0: V3):
        """The couple on the proximal link 1: -M e_x and the reaction mu_0 t_1."""
        st = V3(zero, zero, zero)
        if wp.static(MOMENT):
            st = V3(-em, zero, zero)
        if wp.static(HELD):
            st = st + mu0 * t0
        return st

    @wp.func(module=MOD)
    def twist_row(chart: bool, t: V3, w: V3, c0: S):
        """d(omega . t) of an end link per unit of its own unknown, as a row (3,)."""
        T, W = unknown_blocks(chart, t, w, c0)
        return wp.transpose(W) * t + wp.transpose(T) * w

    return SimpleNamespace(distal_couple=distal_couple, proximal_couple=proximal_couple, twist_row=twist_row)
