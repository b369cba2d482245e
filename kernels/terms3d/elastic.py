"""Elastic moments of the 3D rod (docs/model3d.md): bending and twist at the joints, and the clamp
at the proximal end; their contributions to the torque rows and the Jacobian blocks.

Joint k (between links k-1 and k) carries psi_k = log(P_{k-1}^T P_k) (P-body axes of link k-1) on
the branch continued from the last accepted step, and the moment (1/h) P_{k-1} J_r^{-1}(psi_k) K psi_k,
K = diag(twist_ratio, 1, 1) in the body axes (t, d1, d2).  In world axes P K P^T = I + (tr - 1) t t^T
(t the tangent of link k-1).  The clamp puts -C log P_1 on link 1 (E_b / L units throughout)."""
from types import SimpleNamespace

import warp as wp


def make_elastic(c, rot) -> SimpleNamespace:
    S, V3, V4, MOD, n = c.S, c.V3, c.V4, c.MOD, c.n
    h, one, half_pi, two_pi = c.h, c.one, c.half_pi, c.two_pi
    qmul, qconj, qlog, qrot, jrinv_apply, jinv_pair = rot.qmul, rot.qconj, rot.qlog, rot.qrot, rot.jrinv_apply, \
        rot.jinv_pair
    jinv_coef, jinv_dcoef, jinv_pair_c, half = rot.jinv_coef, rot.jinv_dcoef, rot.jinv_pair_c, c.half

    @wp.func(module=MOD)
    def joint_psi(qa: V4, qb: V4, prev: V3):
        """Joint rotation vector of P_a^T P_b (P-body axes of link a) on the branch continued from
        ``prev`` (the accepted step's): the principal log, or for |psi| > pi/2 its other
        representative psi (1 - 2 pi / |psi|) when that is closer to prev, so that a joint folds
        through pi continuously, as 2D's unbounded joint angle does."""
        psi = qlog(qmul(qconj(qa), qb))
        th = wp.length(psi)
        if th > half_pi:
            alt = psi * (one - two_pi / th)
            if wp.length(alt - prev) < wp.length(psi - prev):
                psi = alt
        return psi

    @wp.func(module=MOD)
    def accept_psi(pq: wp.array2d(dtype=V4), psp: wp.array2d(dtype=V3), r: int):
        """psp <- the joint rotations of the state pq on their continued branches."""
        for k in range(1, n):
            psp[k, r] = joint_psi(pq[k - 1, r], pq[k, r], psp[k, r])

    @wp.func(module=MOD)
    def joint_moment(qa: V4, qb: V4, prev: V3, tr: S):
        """(m, phw): the moment link a exerts on link b at their joint (world axes) and the joint's
        world rotation vector phw = P_a psi."""
        psi = joint_psi(qa, qb, prev)
        kp = V3(tr * psi[0], psi[1], psi[2])
        return qrot(qa, jrinv_apply(psi, kp)) / h, qrot(qa, psi)

    @wp.func(module=MOD)
    def joint_blocks(ta: V3, phw: V3, tr: S):
        """(E0, Em): d(-m_k) per unit of dphi_k and of dphi_{k-1}, world axes, with p = phw, A =
        I + (tr - 1) t_a t_a^T, v = A p (= P_a K psi), g = J_r^{-1}(p) v (= h m) and W = d g / d p:
        W = J_r^{-1}(p) A - [v]/2 - c ([p x v] + [p][v]) + (c' / |p|) (p x (p x v)) p^T ([.]: the
        cross-product matrix, c = ``jinv_coef``); E0 = -(1/h) W J_l^{-1}(p), Em = (1/h) (W J_l^{-1}(p)
        + [g]) (the second term: the rotation of link k-1's frame).  tr = 1: W = I, (-(1/h) J_l^{-1},
        (1/h) J_r^{-1})."""
        A = wp.identity(n=3, dtype=S) + (tr - one) * wp.outer(ta, ta)
        th = wp.length(phw)
        cf = jinv_coef(th)
        jl, jr = jinv_pair_c(phw, cf)
        v = A * phw
        pv = wp.cross(phw, v)
        W = jr * A - half * wp.skew(v) - cf * (wp.skew(pv) + wp.skew(phw) * wp.skew(v)) \
            + jinv_dcoef(th) * wp.outer(wp.cross(phw, pv), phw)
        WJ = W * jl
        return -WJ / h, (WJ + wp.skew(jr * v)) / h

    @wp.func(module=MOD)
    def clamp_torque(q0: V4, cc: S):
        return -cc * qlog(q0)

    @wp.func(module=MOD)
    def clamp_block(q0: V4, cc: S):
        """d(-C log P_1) per unit of dphi_1: -C J_l^{-1}(log P_1)."""
        jl, jr = jinv_pair(qlog(q0))
        return -cc * jl

    return SimpleNamespace(joint_psi=joint_psi, accept_psi=accept_psi, joint_moment=joint_moment,
                           joint_blocks=joint_blocks, clamp_torque=clamp_torque, clamp_block=clamp_block)
