"""Where the chain solver keeps a run's factors: the layouts of its per-link numbers, apart from
the kernels that fill and read them (``chain.py``, ``rate_sweep.py``, ``onchip.py``) and from the
sweeps that use them (``sweeps.py``, which take the numbers as values).

Each class maps a stored number to its row; a kernel indexes with the class attribute
(``cf[GlobalFactors.IDD, k, r]``), a compile-time constant.
"""


class GlobalFactors:
    """The factor array ``jac`` of the chain's global-memory variants, per run [ROWS, max(N, 8)]
    (``chain.factor_shape``), link k in column k: its pivot inverse IDD, elimination coefficients
    S0, S1, S2, Q0, Q1, the couplings UX, UY, GVX, GVY, WX, WY (``sweeps``), its tangent TX, TY =
    (cos, sin) theta_k at the factorisation and KU, its elastic coupling to link k+1.  Row CPL holds
    the 2x2 complement in columns 0:4 and, for free ends, B in 4:8.  The fused rate solve keeps
    IDD..Q1 without S2 (the rate system has no coupling; wx, wy and the tangent from its trig
    arrays)."""
    IDD, S0, S1, S2, UX, UY, GVX, GVY, Q0, Q1, WX, WY, TX, TY, KU, CPL = range(16)
    ROWS = 16


class OnchipFactors:
    """A run's per-link numbers in the on-chip kernel's scratch (float32 in either state precision,
    element (row * N + k, lane) in dynamic shared memory): IDD, S0, S1, Q0, Q1 of the elimination
    and the backward sweep's psi_k (XV).  Recomputed instead of stored: s2 = kh idd, ku = -kh, wx, wy
    and the tangent from the trig cache; the 2x2 complement stays in registers."""
    IDD, S0, S1, Q0, Q1, XV = range(6)
    ROWS = 6
