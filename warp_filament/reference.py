"""Independent reference: the N+6 system of model.md assembled densely in numpy, integrated by scipy.

This follows ``docs/model.md`` literally (coordinates q = (x_1, y_1, theta_1, alpha_2..alpha_N),
torque balances of the sub-filaments j..N about x_j) and shares no code with the Warp engine, which
works in segment angles.  It is slow (O(N^3) per right-hand side) and meant for tests and benchmarks.
scipy is imported lazily: it is a test/bench dependency, not a runtime one.
"""
from __future__ import annotations

import numpy as np


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def geometry(q: np.ndarray, n: int):
    """Segment angles (n,), tangents (n,2), normals (n,2) and nodes (n+1,2) of one state q (n+2,)."""
    h = 1.0 / n
    theta = q[2] + np.concatenate(([0.0], np.cumsum(q[3:])))
    t = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    nrm = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    nodes = np.concatenate([q[None, :2], q[None, :2] + h * np.cumsum(t, axis=0)])
    return theta, t, nrm, nodes


def drag_maps(q: np.ndarray, n: int, gamma: float):
    """Linear maps from dq/dt (m = n+2 rates) to segment drag: F (n, 2, m), tau about x_i (n, m),
    base velocities v (n, 2, m), omega (n, m) and the distal end velocity (2, m)."""
    h = 1.0 / n
    theta, t, nrm, nodes = geometry(q, n)
    m = n + 2
    # Velocity maps: dq/dt -> (v_i, omega_i) for each segment, as matrices over the m rates.
    dtheta = np.zeros((n, m))                      # omega_i = theta1' + sum_{k=2..i} alpha_k'
    dtheta[:, 2:] = np.tril(np.ones((n, n)))
    v = np.zeros((n, 2, m))                        # v_i = x1' + sum_{k<i} h omega_k n_k
    v[:, 0, 0] = 1.0
    v[:, 1, 1] = 1.0
    step = h * nrm[:, :, None] * dtheta[:, None, :]                # (n, 2, m): h n_k omega_k
    v[1:] += np.cumsum(step, axis=0)[:-1]
    vend = v[-1] + step[-1]                        # dx_{N+1}/dt
    vt = np.einsum("ik,ikm->im", t, v)
    vn = np.einsum("ik,ikm->im", nrm, v)
    F = -h * (gamma * vt[:, None, :] * t[:, :, None] + vn[:, None, :] * nrm[:, :, None]) \
        - 0.5 * h**2 * dtheta[:, None, :] * nrm[:, :, None]            # (n, 2, m)
    tau = -0.5 * h**2 * vn - h**3 / 3.0 * dtheta                      # (n, m), about x_i
    return F, tau, v, dtheta, vend


def contact_pairs(n: int):
    """(p, i) index arrays of the steric pairs: interior node p (1..n-1, 0-based) and interior
    segment i (1..n-2, nodes i, i+1) with p not in {i-1, i, i+1, i+2}."""
    p, i = np.meshgrid(np.arange(1, n), np.arange(1, n - 1), indexing="ij")
    keep = (p < i - 1) | (p > i + 2)
    return p[keep], i[keep]


def pair_gaps(nodes: np.ndarray):
    """(p, i, s, gap) of every steric pair of one polyline nodes (n+1, 2): the closest point of
    segment i to node p at the fraction s along it, gap (pairs, 2) from that point to the node."""
    p, i = contact_pairs(len(nodes) - 1)
    seg = nodes[i + 1] - nodes[i]
    w = nodes[p] - nodes[i]
    s = np.clip(np.einsum("kj,kj->k", w, seg) / np.einsum("kj,kj->k", seg, seg), 0.0, 1.0)
    return p, i, s, w - s[:, None] * seg


def steric(nodes: np.ndarray, reach: float, strength: float):
    """Steric energy U = strength sum (reach / d - 1)^2 over pairs closer than reach, and the node
    forces -dU/dx (n+1, 2): nodes (n+1, 2)."""
    p, i, s, gap = pair_gaps(nodes)
    d = np.linalg.norm(gap, axis=1)
    on = d < reach
    rho = d[on] / reach
    energy = float(strength * np.sum((1.0 / rho - 1.0) ** 2))
    dudd = -2.0 * strength * (1.0 / rho - 1.0) / (rho**2 * reach)
    push = -(dudd / d[on])[:, None] * gap[on]          # force on the node, along the gap
    f = np.zeros_like(nodes)
    np.add.at(f, p[on], push)
    np.add.at(f, i[on], -(1.0 - s[on])[:, None] * push)
    np.add.at(f, i[on] + 1, -s[on][:, None] * push)
    return energy, f


def assemble(q: np.ndarray, n: int, gamma: float, bu: float, a: float, clamp: float, contact=None):
    """A (n+6, n+6) and B (n+6,) with A [dq/dt; f0x, f0y, fNx, fNy] = B (model.md, unit time tau).
    contact: (range, strength) of the steric node forces (``steric``), or None."""
    h = 1.0 / n
    nodes = geometry(q, n)[3]
    fc = np.zeros_like(nodes) if contact is None else steric(nodes, *contact)[1]
    m = n + 2
    F, tau, _, _, vend = drag_maps(q, n, gamma)
    A = np.zeros((n + 6, n + 6))
    B = np.zeros(n + 6)
    A[0:2, :m] = F.sum(axis=0)
    A[0, m + 0] = A[1, m + 1] = 1.0               # f_0
    A[0, m + 2] = A[1, m + 3] = 1.0               # f_N
    # torque balance of segments j..N about x_j: sum_{i>=j} (x_i - x_j) x F_i + tau_i, from suffix
    # sums of x_i x F_i, F_i and tau_i
    def suffix(x):
        return np.cumsum(x[::-1], axis=0)[::-1]
    xn = nodes[:n]
    sf = suffix(F)                                                   # (n, 2, m)
    A[2:2 + n, :m] = suffix(xn[:, 0:1] * F[:, 1, :] - xn[:, 1:2] * F[:, 0, :]) \
        - (xn[:, 0:1] * sf[:, 1, :] - xn[:, 1:2] * sf[:, 0, :]) + suffix(tau)
    lever = nodes[n] - xn                                            # lever x f_N
    A[2:2 + n, m + 2] = -lever[:, 1]
    A[2:2 + n, m + 3] = lever[:, 0]
    B[2] = clamp * q[2]
    B[3:2 + n] = q[3:] / h
    if contact is not None:                       # steric torque about x_j
        tq = suffix(_cross(nodes[1:], fc[1:]))                        # sum_{i>j} x_i x f_i
        B[2:2 + n] -= tq - _cross(xn, suffix(fc[1:]))
    A[n + 2, 0] = 1.0
    B[n + 2] = (1.0 - a) * bu
    A[n + 3, 1] = 1.0
    A[n + 4, :m] = vend[0]
    B[n + 4] = -(1.0 + a) * bu
    A[n + 5, :m] = vend[1]
    return A, B


def rates(q, n, gamma, bu, a, clamp, contact=None):
    """(dq/dt (n+2,), f (4,)) at state q, one step of iterative refinement on the dense solve."""
    A, B = assemble(q, n, gamma, bu, a, clamp, contact)
    x = np.linalg.solve(A, B)
    x += np.linalg.solve(A, B - A @ x)
    return x[: n + 2], x[n + 2:]


def euler_load(n: int, clamp: float = 0.0) -> float:
    """Euler buckling load of the N-link chain (units of model.md, bending stiffness 1): the smallest P
    with K theta = h P theta on {sum theta = 0}, the torque balances linearised about the straight
    state with both ends on the axis; K the chain's bending stiffness (1/h per joint, C on link 1).
    Continuum limits pi^2 (pinned) and 20.19 (clamped-pinned); N = 30: 9.8606 (C = 0), 20.42 (C = 100)."""
    h = 1.0 / n
    k = np.zeros((n, n))
    for j in range(1, n):
        k[j, j] += 1 / h
        k[j - 1, j - 1] += 1 / h
        k[j, j - 1] -= 1 / h
        k[j - 1, j] -= 1 / h
    k[0, 0] += clamp
    basis = np.linalg.qr(np.concatenate([np.ones((n, 1)), np.eye(n)[:, : n - 1]], axis=1))[0][:, 1:]
    return float(np.linalg.eigvalsh(basis.T @ k @ basis).min() / h)


def dissipation(q: np.ndarray, qdot: np.ndarray, n: int, gamma: float) -> float:
    """Viscous dissipation -sum_i (F_i . v_i + tau_i omega_i) >= 0 at state q with rates qdot."""
    F, tau, v, om, _ = drag_maps(q, n, gamma)
    return -float(np.einsum("ikm,m,ikl,l->", F, qdot, v, qdot) + np.einsum("im,m,il,l->", tau, qdot, om, qdot))


def solve_reference(q0, n, gamma, bu, a, clamp, t_eval, rtol=1e-10, atol=1e-18, method="LSODA"):
    """Integrate one filament with scipy's adaptive solver; returns (q (len(t), n+2), f (len(t), 4)).

    LSODA (BDF when stiff) at rtol 1e-10 agrees with rtol 1e-9 to ~1e-8 L in final node positions
    at Bu = 100 and takes ~30 s; scipy's Radau stalls in the singular start at these tolerances."""
    from scipy.integrate import solve_ivp

    def rhs(_t, q):
        return rates(q, n, gamma, bu, a, clamp)[0]

    # Angles start near 1e-7: give them an absolute tolerance far below, positions a plain one.
    atol_v = np.full(n + 2, atol)
    atol_v[:2] = max(atol, 1e-12)
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), q0, method=method, t_eval=t_eval, rtol=rtol,
                    atol=atol_v, first_step=1e-18 * (t_eval[-1] - t_eval[0]))
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    q = sol.y.T
    f = np.array([rates(qq, n, gamma, bu, a, clamp)[1] for qq in q])
    return q, f
