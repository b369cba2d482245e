"""Steric contact (effect "steric contact"): repulsion between every interior node p (1..N-1) and
every interior segment i (1..N-2) more than one link away, U = eps sum (delta / d - 1)^2 for
d < delta (delta = cpar[0] the range in L, eps = cpar[1] the strength in E_b / L); the end links
ride on the drive guides, which pass each other as the drive requires.  It couples distant
links, so it needs the dense solver (registry: ``warp_filament.effects``).

``make_contact(ctx)`` gives ``prepare`` (node positions into ctc[0:2], dU/dtheta into ctc[4];
ctc: (5, N+1, runs)), the residual term ``residual`` (subtracts dU/dtheta_k), the dense Jacobian
term ``jacobian`` (adds the Hessian of U), ``interior_crossing`` and the converged step's check
``check`` (STATUS_CROSSED where two interior segments cross).
"""
from types import SimpleNamespace

import warp as wp

from ..status import STATUS_CROSSED, STATUS_OK


def make_contact(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module

    @wp.func(module=MOD)
    def node_positions(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S), r: int):
        """ctc[0:2, j] <- node j relative to node 0 (j = 0..N)."""
        px = S(0.0)
        py = S(0.0)
        ctc[0, 0, r] = px
        ctc[1, 0, r] = py
        for i in range(n):
            px = px + h * cs[i, r]
            py = py + h * sn[i, r]
            ctc[0, i + 1, r] = px
            ctc[1, i + 1, r] = py

    @wp.func(module=MOD)
    def pair_gap(ctc: wp.array3d(dtype=S), p: int, i: int, reach: S, r: int):
        """(d, s, dx, dy): distance of node p from segment i (nodes i, i+1), the closest point's
        fraction s along it and the vector from that point to the node; d = reach when farther."""
        ax = ctc[0, i, r]
        ay = ctc[1, i, r]
        wx = ctc[0, p, r] - ax
        wy = ctc[1, p, r] - ay
        out = V4(reach, zero, zero, zero)
        if wx * wx + wy * wy < (reach + h) * (reach + h):
            bx = ctc[0, i + 1, r] - ax
            by = ctc[1, i + 1, r] - ay
            sf = wp.clamp((wx * bx + wy * by) / (bx * bx + by * by), zero, one)
            dx = wx - sf * bx
            dy = wy - sf * by
            out = V4(wp.sqrt(dx * dx + dy * dy), sf, dx, dy)
        return out

    @wp.func(module=MOD)
    def contact_gradient(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                         cpar: wp.array(dtype=S), r: int):
        """ctc[4, k] <- dU/d theta_k of the steric energy U = eps sum (delta / d - 1)^2 (d < delta)
        over interior nodes p (1..N-1) and interior segments i (1..N-2: the end links ride on the drive
        guides, which pass each other as the drive requires) with p not in {i-1, .., i+2}; returns U.
        The pair force -dU/dd e (e from the segment's closest point to the node) acts on node p and,
        split (1 - s, s), oppositely on the segment's nodes; dU/d theta_k = -h n_k . sum_{j>k} F_j."""
        dl = cpar[0]
        ep = cpar[1]
        node_positions(cs, sn, ctc, r)
        for j in range(n + 1):
            ctc[2, j, r] = zero
            ctc[3, j, r] = zero
        u = S(0.0)
        for p in range(1, n):
            for i in range(1, n - 1):
                if p < i - 1 or p > i + 2:
                    gp = pair_gap(ctc, p, i, dl, r)
                    if gp[0] < dl:
                        rho = gp[0] / dl
                        iv = one / rho - one
                        u = u + ep * iv * iv
                        g = -two * ep * iv / (rho * rho * dl * gp[0])     # dU/dd / d
                        ex = gp[2] * g
                        ey = gp[3] * g
                        ctc[2, p, r] = ctc[2, p, r] - ex
                        ctc[3, p, r] = ctc[3, p, r] - ey
                        ctc[2, i, r] = ctc[2, i, r] + (one - gp[1]) * ex
                        ctc[3, i, r] = ctc[3, i, r] + (one - gp[1]) * ey
                        ctc[2, i + 1, r] = ctc[2, i + 1, r] + gp[1] * ex
                        ctc[3, i + 1, r] = ctc[3, i + 1, r] + gp[1] * ey
        sx = S(0.0)
        sy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            sx = sx + ctc[2, k + 1, r]
            sy = sy + ctc[3, k + 1, r]
            ctc[4, k, r] = -h * (-sn[k, r] * sx + cs[k, r] * sy)
        return u

    @wp.func(module=MOD)
    def arc_weight(k: int, i: int, p: int, sf: S):
        """w_k of dd/dtheta_k = h e.n_k w_k for node p and segment i (closest point at fraction sf):
        1 - sf at k = i and 1 between them when p > i; -1 between them and -sf at k = i when p < i."""
        w = one
        if k == i:
            w = one - sf
            if p < i:
                w = -sf
        elif p < i:
            w = -one
        return w

    @wp.func(module=MOD)
    def add_contact_hessian(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                            cpar: wp.array(dtype=S), jac: wp.array3d(dtype=S), r: int):
        """jac[k, l] += d^2 U / d theta_k d theta_l of the steric energy: U'' grad d grad d^T + U' Hess d
        per touching pair, node positions from the ``contact_gradient`` call at the same state.
        grad d_k = h e.n_k w_k with w = (1 - s at k = i, 1 for i < k < p) or (-1 for p <= k < i, -s at
        k = i).  Hess d: closest point inside the segment (distance to its line, d = (x_p - x_i).e):
        -h (t_k.e) c_k on the diagonal, -(e.n_i) h c_k n_k.t_i in row and column i and -d at (i, i),
        c_k = [k < p] - [k < i]; at an end of the segment (distance between two nodes, c = w):
        -h (t_k.e) c_k on the diagonal plus (h (t.e) c)(h (t.e) c)^T / d."""
        dl = cpar[0]
        ep = cpar[1]
        for p in range(1, n):
            for i in range(1, n - 1):
                if p < i - 1 or p > i + 2:
                    gp = pair_gap(ctc, p, i, dl, r)
                    if gp[0] < dl:
                        d = gp[0]
                        sf = gp[1]
                        rho = d / dl
                        iv = one / rho - one
                        kp = ep * (S(6.0) / (rho * rho * rho * rho) - S(4.0) / (rho * rho * rho)) / (dl * dl)
                        fp = -two * ep * iv / (rho * rho * dl)          # dU/dd
                        ex = gp[2] / d
                        ey = gp[3] / d
                        line = sf > zero and sf < one
                        sg = -ex * sn[i, r] + ey * cs[i, r]              # e.n_i
                        lo = i
                        hi = p - 1
                        if p < i:
                            lo = p
                            hi = i
                        if line:
                            jac[i, i, r] = jac[i, i, r] - fp * d
                        for k in range(lo, hi + 1):
                            wk = arc_weight(k, i, p, sf)
                            ck = h * (-ex * sn[k, r] + ey * cs[k, r]) * wk
                            ak = ex * cs[k, r] + ey * sn[k, r]           # t_k.e
                            c2 = wk
                            if line and k == i:
                                c2 = zero
                                if p > i:
                                    c2 = one
                            jac[k, k, r] = jac[k, k, r] - fp * h * ak * c2
                            if line:
                                v = -fp * sg * h * c2 * (-sn[k, r] * cs[i, r] + cs[k, r] * sn[i, r])
                                jac[k, i, r] = jac[k, i, r] + v
                                jac[i, k, r] = jac[i, k, r] + v
                            for l in range(lo, hi + 1):
                                wl = arc_weight(l, i, p, sf)
                                cl = h * (-ex * sn[l, r] + ey * cs[l, r]) * wl
                                hkl = kp * ck * cl
                                if not line:
                                    al = ex * cs[l, r] + ey * sn[l, r]
                                    hkl = hkl + fp * h * h * ak * wk * al * wl / d
                                jac[k, l, r] = jac[k, l, r] + hkl

    @wp.func(module=MOD)
    def interior_crossing(th: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                          ctc: wp.array3d(dtype=S), r: int):
        """True if two non-adjacent segments, neither holding a driven end node, intersect at theta
        (cs, sn: its cos, sin, from the caller)."""
        node_positions(cs, sn, ctc, r)
        hit = bool(False)
        for a_ in range(1, n - 1):
            ax = ctc[0, a_, r]
            ay = ctc[1, a_, r]
            bx = ctc[0, a_ + 1, r] - ax
            by = ctc[1, a_ + 1, r] - ay
            for b_ in range(a_ + 2, n - 1):
                cx = ctc[0, b_, r]
                cy = ctc[1, b_, r]
                dx = ctc[0, b_ + 1, r]
                dy = ctc[1, b_ + 1, r]
                o1 = bx * (cy - ay) - by * (cx - ax)
                o2 = bx * (dy - ay) - by * (dx - ax)
                ux = dx - cx
                uy = dy - cy
                o3 = ux * (ay - cy) - uy * (ax - cx)
                o4 = ux * (ay + by - cy) - uy * (ax + bx - cx)
                if o1 * o2 < zero and o3 * o4 < zero:
                    hit = True
        return hit

    @wp.func(module=MOD, inline=True)
    def contact_check(th: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """The check of a converged step at theta (cs, sn: its cos, sin): STATUS_CROSSED where two
        interior segments cross (``interior_crossing``; the repulsion was too weak for the step),
        else STATUS_OK."""
        code = int(STATUS_OK)
        if interior_crossing(th, cs, sn, ctc, r):
            code = STATUS_CROSSED
        return code

    @wp.func(module=MOD, inline=True)
    def contact_residual(xi: S, i: int, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                         ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """Newton right-hand side of link i minus dU/dtheta_i (from ``prepare``)."""
        return xi - ctc[4, i, r]

    return SimpleNamespace(name="contact", prepare=contact_gradient, residual=contact_residual,
                           jacobian=add_contact_hessian, interior_crossing=interior_crossing, check=contact_check,
                           in_rates=True)
