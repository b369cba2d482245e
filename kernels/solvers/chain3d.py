"""O(N) solve of the 3D rod's linear systems (the Newton system and the rate system) by 3x3-block
elimination along the chain (docs/model3d.md), the 3D counterpart of ``chain``: the same system as
the dense matrix of ``rod3d`` factored by LU, in O(N) per solve.

Unknowns: u_k (3 per link: dphi_k, or omega_k in the rate system) and the boundary unknowns
z = (f_N[, mu_0, mu_N]).  A backward sweep writes each link's unknown as
u_k = Kv dv_k + Km u_{k-1} + Kz z + Kc (dv_k: the velocity change of node k) while carrying the
sub-filament sums dST_k, dSF_k in the same form; a forward sweep writes u_k = Uz_k z + uc_k and
accumulates the end rows as a P x P system for z (Gaussian elimination with partial pivoting); a last
forward sweep evaluates u_k.  The backward sweep computes each torque row as it eliminates it, so
that a Newton iteration reads its state twice (the residual's forward pass, this sweep) instead of
storing and reloading the rows.  The elimination runs in the factor type F (the state's type, or
float32 under a float64 residual: ``solve32``); its inputs are the forward pass's arrays, its factors
are stored in kv (Kv, then Uz), km, kl, kc (Kc, then uc) and, with held twist, k0, kn (Scratch3's
factors of that type).
"""
from types import SimpleNamespace

import warp as wp


def make_chain3d(c, drag, elastic, ends, rows, F, tag: str) -> SimpleNamespace:
    """``solve`` in the factor type F (wp.float64 or wp.float32), named ``chain3d_solve_<tag>`` in
    the variant's module.  drag, elastic, ends: the term namespaces (``terms3d``); rows: the
    residual's parts (``rod3d.make_residual``): the backward sweep computes each torque row where it
    eliminates it (``link_row``), so that it runs after ``forward_pass`` and ``end_rows`` alone (the
    residual's torque rows, sfn and phw are not read)."""
    S, V3, V4, MOD, n = c.S, c.V3, c.V4, c.MOD, c.n
    HELD, CLAMP = c.held, c.clamp
    NF = 3 * n
    P = 5 if HELD else 3
    VF, MF = (wp.vec3d, wp.mat33d) if F == wp.float64 else (wp.vec3f, wp.mat33f)
    MP = wp.types.matrix(shape=(P, P), dtype=F)
    VP = wp.types.vector(length=P, dtype=F)
    fz, f1, fh = F(0.0), F(1.0), F(1.0 / n)
    own_blocks, velocity_blocks, velocity_change = drag.own_blocks, drag.velocity_blocks, drag.velocity_change
    joint_blocks, clamp_block, twist_row = elastic.joint_blocks, elastic.clamp_block, ends.twist_row
    link_row, distal_couple = rows.link_row, ends.distal_couple

    def solve(chart: bool, c0: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S,
              pq: wp.array2d(dtype=V4), psp: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3),
              tg: wp.array2d(dtype=V3), vel: wp.array2d(dtype=V3), res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
              kv: wp.array2d(dtype=MF), km: wp.array2d(dtype=MF), kl: wp.array2d(dtype=MF),
              kc: wp.array2d(dtype=VF), k0: wp.array2d(dtype=VF), kn: wp.array2d(dtype=VF), r: int):
        """x <- the solution of (the linearisation of ``residual``) x = -res at the state that
        ``forward_pass`` and ``end_rows`` left in tg, om, vel and the end rows of res; the torque rows
        computed here from lam (f_N), mu, em, the clamp and psp.  False on a zero pivot."""
        I3 = wp.identity(n=3, dtype=F)
        Z3 = MF()
        zv = VF(fz, fz, fz)
        # representation at level n: dST_n = U1 u_{n-1} + W1 z, dSF_n = df_N
        S1 = Z3
        U1 = Z3
        W1 = Z3
        w0v = zv
        wnv = zv
        wc = zv
        S2 = Z3
        U2 = Z3
        W2 = I3
        w20 = zv
        w2n = zv
        wc2 = zv
        if wp.static(HELD):
            wnv = VF(tg[n - 1, r])
            if chart:
                U1 = -F(mun) * wp.skew(VF(tg[n - 1, r]))
        ok = bool(True)
        sf = lam                             # the rows' running sums (``link_row``)
        st = distal_couple(em, mun, tg[n - 1, r])
        for jj in range(n):
            k = n - 1 - jj
            t = tg[k, r]
            wk = om[k, r]
            vk = vel[k, r]
            sfk = VF(sf)
            row, sf, st, phk = link_row(k, t, wk, vk, sf, st, mu0, cc, em, gm, zeta, tr, pq, psp, r)
            rk = VF(F(row[0]), F(row[1]), F(row[2]))
            CF_, CT_, B_ = own_blocks(chart, t, wk, vk, gm, zeta, c0)
            AF_, AT_ = velocity_blocks(t, gm)
            CF, CT, Bk, AF, AT = MF(CF_), MF(CT_), MF(B_), MF(AF_), MF(AT_)
            tf = VF(t)
            Tl = Z3
            if chart:
                Tl = -wp.skew(tf)
            Hk = fh * wp.skew(tf)
            E0 = Z3
            Em = Z3
            if chart:
                if k >= 1:
                    e0, em_ = joint_blocks(tg[k - 1, r], phk, tr)
                    E0 = MF(e0)
                    Em = MF(em_)
                else:
                    if wp.static(CLAMP):
                        E0 = MF(clamp_block(pq[0, r], cc))
                    if wp.static(HELD):
                        E0 = E0 + F(mu0) * Tl
            av = S1 + AT + Hk * S2
            au = S1 * Bk + U1 + CT - fh * wp.skew(sfk) * Tl + Hk * (S2 * Bk + U2)
            az = W1 + Hk * W2
            ac = wc + Hk * wc2
            az0 = zv
            azn = zv
            if wp.static(HELD):                    # the columns of (mu_0, mu_N)
                az0 = w0v + Hk * w20
                azn = wnv + Hk * w2n
                if k == 0:
                    az0 = az0 + tf                 # the reaction mu_0 t_0 acts on link 1 only
            D = au + E0
            if wp.abs(wp.determinant(D)) == fz:
                ok = False
            Di = wp.inverse(D)
            Kv = -(Di * av)
            Km = -(Di * Em)
            Kz = -(Di * az)
            Kc = -(Di * (rk + ac))
            kv[k, r] = Kv
            km[k, r] = Km
            kl[k, r] = Kz
            kc[k, r] = Kc
            bv_ = S2 + AF
            bu_ = S2 * Bk + U2 + CF
            if wp.static(HELD):
                Kz0 = -(Di * az0)
                Kzn = -(Di * azn)
                k0[k, r] = Kz0
                kn[k, r] = Kzn
                w0v = az0 + au * Kz0
                wnv = azn + au * Kzn
                w20 = w20 + bu_ * Kz0
                w2n = w2n + bu_ * Kzn
            S1 = av + au * Kv
            U1 = au * Km
            W1 = az + au * Kz
            wc = ac + au * Kc
            S2n = bv_ + bu_ * Kv
            U2 = bu_ * Km
            W2 = W2 + bu_ * Kz
            wc2 = wc2 + bu_ * Kc
            S2 = S2n
        # forward: u_k = Uz z + uc (stored over Kv, Kc); the end rows accumulate
        vz = Z3
        vz0 = zv
        vzn = zv
        vc = zv
        mz = Z3
        mz0 = zv
        mzn = zv
        mc = zv
        gz = Z3
        gz0 = zv
        gzn = zv
        gc = zv
        hz0 = zv            # held rows: row vectors over z (f_N part), and their mu_0 / mu_N / constant parts
        h00 = fz
        h0n = fz
        h0c = fz
        hzn = zv
        hn0 = fz
        hnn = fz
        hnc = fz
        sg = MF(f1, fz, fz, fz, -f1, fz, fz, fz, -f1)
        for k in range(n):
            t = tg[k, r]
            tf = VF(t)
            Kv = kv[k, r]
            Km = km[k, r]
            uz = Kv * vz + Km * mz + kl[k, r]
            uc = Kv * vc + Km * mc + kc[k, r]
            uz0 = zv
            uzn = zv
            if wp.static(HELD):
                uz0 = Kv * vz0 + Km * mz0 + k0[k, r]
                uzn = Kv * vzn + Km * mzn + kn[k, r]
            G = fh * (sg * wp.skew(tf))           # rows: d(shortening), d(h t_y), d(h t_z) per unknown
            gz = gz + G * uz
            gc = gc + G * uc
            if wp.static(HELD):
                gz0 = gz0 + G * uz0
                gzn = gzn + G * uzn
                if k == 0 or k == n - 1:           # the held row of this end link over (z, mu_0, mu_N, 1)
                    hr = VF(twist_row(chart, t, om[k, r], c0))
                    hz, hm0, hmn, hc = wp.transpose(uz) * hr, wp.dot(hr, uz0), wp.dot(hr, uzn), wp.dot(hr, uc)
                    if k == 0:
                        hz0, h00, h0n, h0c = hz, hm0, hmn, hc
                    if k == n - 1:
                        hzn, hn0, hnn, hnc = hz, hm0, hmn, hc
            Bk = MF(velocity_change(chart, t, om[k, r], c0))
            vz = vz + Bk * uz
            vc = vc + Bk * uc
            mz = uz
            mc = uc
            kv[k, r] = uz
            kc[k, r] = uc
            if wp.static(HELD):
                vz0 = vz0 + Bk * uz0
                vzn = vzn + Bk * uzn
                mz0 = uz0
                mzn = uzn
                k0[k, r] = uz0
                kn[k, r] = uzn
        # the P x P system for z, Gaussian elimination with partial pivoting
        A = MP()
        bb = VP()
        for i in range(3):
            for j in range(3):
                A[i, j] = gz[i, j]
            if wp.static(HELD):
                A[i, 3] = gz0[i]
                A[i, 4] = gzn[i]
            bb[i] = -F(res[NF + i, r]) - gc[i]
        if wp.static(HELD):
            for j in range(3):
                A[3, j] = hz0[j]
                A[4, j] = hzn[j]
            A[3, 3] = h00
            A[3, 4] = h0n
            A[4, 3] = hn0
            A[4, 4] = hnn
            bb[3] = -F(res[NF + 3, r]) - h0c
            bb[4] = -F(res[NF + 4, r]) - hnc
        for col in range(P):
            piv = col
            best = wp.abs(A[col, col])
            for i in range(col + 1, P):
                if wp.abs(A[i, col]) > best:
                    best = wp.abs(A[i, col])
                    piv = i
            if best == fz:
                ok = False
            else:
                if piv != col:
                    for j in range(P):
                        tmp = A[col, j]
                        A[col, j] = A[piv, j]
                        A[piv, j] = tmp
                    tmp = bb[col]
                    bb[col] = bb[piv]
                    bb[piv] = tmp
                for i in range(col + 1, P):
                    f = A[i, col] / A[col, col]
                    for j in range(col, P):
                        A[i, j] = A[i, j] - f * A[col, j]
                    bb[i] = bb[i] - f * bb[col]
        zs = VP()
        for ii in range(P):
            i = P - 1 - ii
            acc = bb[i]
            for j in range(i + 1, P):
                acc = acc - A[i, j] * zs[j]
            zs[i] = acc / A[i, i]
        zl = VF(zs[0], zs[1], zs[2])
        for i in range(P):
            x[NF + i, r] = S(zs[i])
        for k in range(n):
            u = kv[k, r] * zl + kc[k, r]
            if wp.static(HELD):
                u = u + zs[3] * k0[k, r] + zs[4] * kn[k, r]
            for cmp in range(3):
                x[3 * k + cmp, r] = S(u[cmp])
        return ok

    return SimpleNamespace(solve=wp.func(solve, module=MOD, name=f"chain3d_solve_{tag}"), factor=F,
                           vec=VF, mat=MF)
