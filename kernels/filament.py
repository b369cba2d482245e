"""Warp kernels for a batch of N-link filaments: one thread per filament, all state in global arrays.

Coordinates inside the kernels are the segment angles theta_1..theta_N (theta_i = theta_1 +
alpha_2 + ... + alpha_i); the proximal end x_1 moves at the imposed speed and is not an unknown.
Per run, the unknowns of one implicit step are theta (N) and the distal contact force
lam = f_N (2), solved by Newton's method on

    r_1 = R(theta) omega + R_x(theta) u_1 + grad E(theta) - G(theta)^T lam = 0     (N, torque balances)
    r_2 = g(theta) - g*(t) = 0                                                   (2, end position)

with omega = c0 theta + b the multistep (BDF) derivative, R the generalised drag matrix (SPD),
G = d(x_{N+1} - x_1)/d theta = h n_k, and the end-to-end constraint written without cancellation
(shortening h sum 2 sin^2(theta/2), lateral offset h sum sin theta), so that it holds to round-off
from the 1e-7 initial noise onwards.  Time in the step tables is rescaled, t = t_final * tau.

Scratch layout is [component, run] (run index fastest) so that threads of a warp touch
consecutive addresses.  Kernels are generated per (N, dtype, effects) by ``build`` and cached.
"""
import functools
import hashlib

import warp as wp

wp.set_module_options({"enable_backward": False})

# Per-run status codes written by the kernels (the host maps them to messages).
STATUS_OK = 0
STATUS_NEWTON = 1      # Newton did not converge within max_newton iterations
STATUS_NONFINITE = 2   # NaN/Inf appeared in the state
STATUS_SINGULAR = 3    # zero pivot in the Newton or rate system
STATUS_CROSSED = 4     # steric contact on, yet two interior segments crossed within one step

HISTORY = 6            # depth of the theta history ring (BDF up to order 5 + its predictor)
SOLVERS = ("chain", "dense")


# On-chip chain kernel (``storage="shared"``): per-thread scratch in dynamic shared memory, run
# (lane) index fastest.  Per link: theta and the BDF history part b in the state precision (the S
# section), and ONCHIP_FACTORS numbers in the factor precision (the F section): 13 elimination
# factors and the back-substitution vector x (s2 = kh idd, ku = -kh and the 2x2 complement, kept
# in registers, are not stored).  Warp's tile element assignment ends in a __syncthreads, so the scratch is reached
# through the native accessors below on the kernel's dynamic shared memory, which an unused
# shared tile of the same size makes Warp reserve; on the CPU device (one run at a time, serial)
# the accessors use a static buffer instead.
ONCHIP_STATE = 2
ONCHIP_FACTORS = 14
ONCHIP_SMEM_MAX = 227 * 1024          # opt-in shared memory per block on H100/H200 (sm_90)
ONCHIP_BLOCKS = (256, 224, 192, 160, 128, 96, 64, 32)          # block sizes tried, largest first
_CPU_WORDS = 1 << 16                  # CPU buffer per accessor (elements): N up to ~2500

_ACC_SNIPPET = """
#if defined(__CUDA_ARCH__)
    extern __shared__ __align__(16) char wpf_onchip_smem[];
    T* p = reinterpret_cast<T*>(wpf_onchip_smem + boff) + (unsigned)slot * blockDim.x + threadIdx.x;
#else
    static T wpf_onchip_buf[%d];
    T* p = wpf_onchip_buf + coff + slot;
#endif
    if (write) { *p = v; return v; }
    return *p;
""" % _CPU_WORDS


@wp.func_native(_ACC_SNIPPET.replace("T*", "double*").replace("static T ", "static double ")
                .replace("<T*>", "<double*>"))
def onchip_f64(slot: int, boff: int, coff: int, v: wp.float64, write: int) -> wp.float64:
    """Per-thread scratch element ``slot`` (float64): CUDA, shared memory at byte offset boff,
    element (slot, threadIdx.x) of a [slot, lane] array; CPU, element coff + slot of a static
    buffer.  write = 1 stores v (and returns it), 0 loads."""
    ...


@wp.func_native(_ACC_SNIPPET.replace("T*", "float*").replace("static T ", "static float ")
                .replace("<T*>", "<float*>"))
def onchip_f32(slot: int, boff: int, coff: int, v: wp.float32, write: int) -> wp.float32:
    """``onchip_f64`` for float32 elements."""
    ...


ONCHIP_LAYOUTS = ("full", "lean", "lean-global", "lean-t", "lean-global-t")
ONCHIP_LEAN_FACTORS = 8               # lean: idd, s0, s1, q0, q1, wx, wy, x (every iteration refactors)


def onchip_bytes(n: int, precision: str = "float64", factor_precision: str | None = None,
                 layout: str = "full") -> int:
    """Shared-memory bytes one run (thread) of the on-chip kernel holds.  layout: "full" (theta, b and
    14 numbers per link: simplified Newton can reuse the factors), "lean" (theta, b and the 8 numbers
    of the forward sweep: every iteration refactors), "lean-global" (the 8 numbers only; theta and b
    in global memory); "-t": the half-angle sines of the update pass are kept (global arrays) for
    the next iteration's backward pass, whose tip velocity and constraint sums the update pass
    accumulates (one sine/cosine pair per link and iteration instead of two, two passes instead of
    three; the same arithmetic)."""
    ws = 8 if precision == "float64" else 4
    wf = 8 if (factor_precision or "float32") == "float64" and precision == "float64" else 4
    state = 0 if "global" in layout else ONCHIP_STATE
    return state * n * ws + (ONCHIP_FACTORS if layout == "full" else ONCHIP_LEAN_FACTORS) * n * wf


def onchip_block(n: int, precision: str = "float64", factor_precision: str | None = None,
                 smem_max: int = ONCHIP_SMEM_MAX, layout: str = "full") -> int:
    """Largest block of ONCHIP_BLOCKS whose scratch fits ``smem_max`` bytes; 0: it does not fit
    (the on-chip kernel falls back to the global-memory fused one)."""
    per = onchip_bytes(n, precision, factor_precision, layout)
    for b in ONCHIP_BLOCKS:
        if b * per <= smem_max:
            return b
    return 0


def factor_shape(n: int, solver: str) -> tuple:
    """Shape (without the run axis) of the per-run factor storage ``jac`` of a solver."""
    return (16, max(n, 8)) if solver == "chain" else (n + 2, n + 2)


def variant_module(**variant):
    """The Warp module of one kernel variant (keywords of ``build``), named by its switches.

    Every variant gets a module of its own: kernels built in closures otherwise all join the module
    of this file, which then recompiles every variant built so far in the process at each new one
    (its generated code, and Warp's CPU compile time, grow with the number of variants: measured
    3.2 s for a variant alone against 9.7 s as the eighth of a process).  The module's name holds N,
    the precision and a digest of all the switches."""
    tag = "_".join(f"{k}{int(v) if isinstance(v, bool) else v}" for k, v in sorted(variant.items()))
    digest = hashlib.sha1(tag.encode()).hexdigest()[:12]           # the same in every process
    mod = wp.get_module(f"{__name__}.n{variant['n']}_{variant['precision']}_{digest}")
    wp.set_module_options({"enable_backward": False}, module=mod)      # no adjoints, as above
    return mod


@functools.lru_cache(maxsize=None)
def build(n: int, precision: str = "float64", clamp: bool = False, reuse_jacobian: bool = True,
          closed_jacobian: bool = True, solver: str = "chain", protocol: bool = False,
          forces: bool = True, free: bool = False, flow: bool = False, thermal: bool = False,
          contact: bool = False, fused: bool = False, storage: str = "global",
          factor_precision: str | None = None, block: int = 0, reuse_first: bool = False, layout: str = "full"):
    """Kernels specialised for ``n`` segments, a precision and the clamp effect.

    Returns a namespace with ``init``, ``advance`` and ``record`` kernels.  ``clamp=False``
    compiles the clamp torque out entirely.  ``reuse_jacobian``: simplified Newton, the LU factors
    of a step's first iterate are kept while successive corrections shrink by at least
    ``newton_keep`` (refactored otherwise); False refactors on every iteration (full Newton).
    ``closed_jacobian``: the drag Jacobian in one closed-form O(N^2) pass (``drag_jacobian``);
    False builds its derivative column by column with N tangent passes (``drag_dtheta``, the
    reference implementation, checked against finite differences); both only for the dense solver.
    ``solver``: "chain" factors the step matrix in O(N) by eliminating the filament link by link
    (``chain_factor``, 16 x N numbers per run); "dense" assembles it (N+2)^2 and uses LU with
    partial pivoting (the reference; O(N^3)).  ``protocol``: the end speed follows the per-grid-point
    tables spd (p) and dsp (D = int p) of a drive protocol; False compiles the constant drive
    (p = 1, D = tau) without them.  ``forces``: the record kernel solves the rate system for the
    contact forces; False compiles that solve out of it (forces recorded as NaN).  Chain solver
    only: ``free`` (no end constraint: x_1 is an unknown, the total force on the filament vanishes),
    ``flow`` (a background linear flow u = G x, drag on the relative velocity; G per batch),
    ``thermal`` (Brownian forces with the RFT drag's covariance, drawn at the start of each step;
    implicit Euler only).  Dense solver only: ``contact`` (steric repulsion between every interior
    node and every segment more than one link away, U = eps sum (delta/d - 1)^2 for d < delta, in
    the residual, its Hessian in the Newton matrix; a step after which two interior segments cross
    is flagged STATUS_CROSSED).  ``fused`` (chain solver without free ends, flow or noise): each
    Newton iteration is one ``newton_sweep`` (three passes over the links, nothing stored but the
    factors and the back-substitution vector) instead of trig + drag + residual + constraint +
    chain_factor + chain_solve + update (about half the memory traffic, some more transcendentals).
    ``storage`` (fused chain only): "global" keeps the per-link vectors in global arrays; "shared"
    (the on-chip kernel) keeps theta, the BDF history part, the back-substitution vector and the
    factors of a run in dynamic shared memory for all the steps of a launch (the history ring stays
    global), ``block`` runs per CUDA block (0: the largest of ONCHIP_BLOCKS that fits; the launch
    must use ``k.block``), factors stored in ``factor_precision`` (None: float32, computed in the
    state precision); where the scratch does not fit, the global fused kernel is built instead
    (``k.storage`` says which).  ``reuse_first``: simplified Newton keeps the first factorisation at
    iteration 2 too (the contraction rate is unknown there; without it iteration 2 refactors).
    ``layout`` (on-chip): what is held per link, see ``onchip_bytes``; "lean" layouts refactor at
    every Newton iteration (full Newton; ``reuse_jacobian`` and ``reuse_first`` do not apply).
    """
    if storage not in ("global", "shared"):
        raise ValueError(f"storage must be 'global' or 'shared', got {storage!r}")
    if storage == "shared":
        fp = factor_precision or "float32"
        if layout not in ONCHIP_LAYOUTS:
            raise ValueError(f"layout must be one of {ONCHIP_LAYOUTS}, got {layout!r}")
        fits = onchip_block(n, precision, fp, layout=layout) if block == 0 else (
            block if block * onchip_bytes(n, precision, fp, layout) <= ONCHIP_SMEM_MAX else 0)
        fusable = solver == "chain" and not (free or flow or thermal)
        same = dict(n=n, precision=precision, clamp=clamp, reuse_jacobian=reuse_jacobian,
                    closed_jacobian=closed_jacobian, solver=solver, protocol=protocol, forces=forces, free=free,
                    flow=flow, thermal=thermal, contact=contact, reuse_first=reuse_first)
        if not fusable or fits == 0:         # fallback: the global-memory (fused) kernel
            return build(**same, fused=fusable or fused)
        if (fits, fp, fused) != (block, factor_precision, True):
            return build(**same, fused=True, storage="shared", factor_precision=fp, block=fits, layout=layout)
    else:
        factor_precision, block, layout = None, 0, "full"
    variant = dict(locals())
    if (free or flow or thermal) and solver != "chain":
        raise ValueError("free ends, background flow and thermal noise need solver = 'chain'")
    if contact and solver != "dense":
        raise ValueError("steric contact needs solver = 'dense' (it couples distant links, which the chain "
                         "elimination cannot take)")
    if solver not in SOLVERS:
        raise ValueError(f"integrator.solver: unknown solver {solver!r}; choose one of {SOLVERS}")
    MOD = variant_module(**variant)
    S = wp.float64 if precision == "float64" else wp.float32
    M = n + 2                      # unknowns of a step: N angles + 2 force components
    h = S(1.0 / n)
    half = S(0.5)
    third = S(1.0 / 3.0)
    zero = S(0.0)
    one = S(1.0)
    two = S(2.0)
    tiny = S(1e-300) if precision == "float64" else S(1e-30)
    isq12 = S(1.0 / 12.0 ** 0.5)
    V2 = wp.vec2d if precision == "float64" else wp.vec2f
    V4 = wp.vec4d if precision == "float64" else wp.vec4f
    CLAMP = clamp
    REUSE = reuse_jacobian
    CLOSED_D = closed_jacobian
    CHAIN = solver == "chain"
    PROT = protocol
    FORCES = forces
    FREE = free
    FLOW = flow
    THERMAL = thermal
    CONTACT = contact
    H = HISTORY
    OK, NEWTON, NONFINITE, SINGULAR = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR
    CROSSED = STATUS_CROSSED
    FUSED = fused and CHAIN and not (FREE or FLOW or THERMAL)   # three-pass Newton iteration (newton_sweep)
    REUSE_FIRST = reuse_first
    UNIQUE = {"enable_backward": False}    # each kernel in its own module, named by its content hash
    ONCHIP = storage == "shared"
    if ONCHIP:
        FP = factor_precision
        F = wp.float64 if (precision == "float64" and FP == "float64") else wp.float32
        ACC_S = onchip_f64 if precision == "float64" else onchip_f32
        ACC_F = onchip_f64 if F == wp.float64 else onchip_f32
        B = block
        LEAN = layout != "full"
        SG = "global" in layout                # theta and b in the global arrays th, bvec
        TC = layout.endswith("-t")             # trig cache (global cs, sn) and the sums from the update pass
        NF = ONCHIP_LEAN_FACTORS if LEAN else ONCHIP_FACTORS
        NS = 0 if SG else ONCHIP_STATE * n      # S-section slots: theta, b
        BOFF = NS * B * (8 if precision == "float64" else 4)     # F section's byte offset (CUDA)
        COFF = NS if ACC_F is ACC_S else 0      # its element offset in the CPU buffer
        WORDS = (BOFF + NF * n * B * (8 if F == wp.float64 else 4) + 7) // 8
        assert NS + NF * n <= _CPU_WORDS
        # F-section components
        if LEAN:
            IDD, S0, S1, Q0, Q1, WX, WY, XV = range(8)
            UX = UY = GVX = GVY = HNX = HNY = 0
        else:
            IDD, S0, S1, UX, UY, GVX, GVY, Q0, Q1, WX, WY, HNX, HNY, XV = range(14)

    @wp.func(module=MOD)
    def trig(th: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), r: int):
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])

    @wp.func(module=MOD)
    def rel_tn(vx: S, vy: S, qx: S, qy: S, c: S, s: S, gf: V4):
        """(t, n) components of a node's velocity (vx, vy), relative to the flow u = G x at the node
        position (qx, qy) when the flow effect is compiled in."""
        wx = vx
        wy = vy
        if wp.static(FLOW):
            wx = vx - (gf[0] * qx + gf[1] * qy)
            wy = vy - (gf[2] * qx + gf[3] * qy)
        return V2(wx * c + wy * s, -wx * s + wy * c)

    @wp.func(module=MOD)
    def drag(om: wp.array2d(dtype=S), u1x: S, u1y: S, gam: S,
             cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
             fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
             out: wp.array2d(dtype=S), px: S, py: S, gf: V4, r: int):
        """out[k] = (R omega + R_x u1)_k, the drag resistance conjugate to theta_k; returns sum F_i.

        With the flow effect the drag acts on the velocity relative to u = G x (gf = G row-major,
        (px, py) = x_1): W_i = V_i - G x_i at node i, and along segment i the relative velocity
        W_i + s (omega_i n_i - G t_i) adds h^2/2 D G t to F_i and h^3/3 n.G t to its moment."""
        vx = u1x
        vy = u1y
        qx = px
        qy = py
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            rv = rel_tn(vx, vy, qx, qy, c, s, gf)
            vt = rv[0]
            vn = rv[1]
            w = om[i, r]
            fx[i, r] = -h * (gam * vt * c - vn * s) + half * h * h * w * s
            fy[i, r] = -h * (gam * vt * s + vn * c) - half * h * h * w * c
            tq[i, r] = -half * h * h * vn - third * h * h * h * w
            if wp.static(FLOW):
                gtx = gf[0] * c + gf[1] * s          # G t
                gty = gf[2] * c + gf[3] * s
                tgt = c * gtx + s * gty              # t.G t
                ngt = -s * gtx + c * gty             # n.G t
                fx[i, r] = fx[i, r] + half * h * h * (gam * tgt * c - ngt * s)
                fy[i, r] = fy[i, r] + half * h * h * (gam * tgt * s + ngt * c)
                tq[i, r] = tq[i, r] + third * h * h * h * ngt
                qx = qx + h * c
                qy = qy + h * s
            vx = vx - h * w * s
            vy = vy + h * w * c
        sx = S(0.0)
        sy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            out[k, r] = -(tq[k, r] + h * (-sn[k, r] * sx + cs[k, r] * sy))
            sx = sx + fx[k, r]
            sy = sy + fy[k, r]
        return V2(sx, sy)

    @wp.func(module=MOD)
    def drag_dtheta(om: wp.array2d(dtype=S), u1x: S, u1y: S, gam: S, l: int,
                    cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                    fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                    dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                    jac: wp.array3d(dtype=S), r: int):
        """Adds d(R omega + R_x u1)/d theta_l (omega held fixed) to column l of jac.

        Needs fx, fy from a preceding ``drag`` call at the same omega."""
        vx = u1x
        vy = u1y
        dvx = S(0.0)
        dvy = S(0.0)
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            w = om[i, r]
            d = S(0.0)
            if i == l:
                d = one
            vt = vx * c + vy * s
            vn = -vx * s + vy * c
            dvt = dvx * c + dvy * s + vn * d
            dvn = -dvx * s + dvy * c - vt * d
            # dF = -h (gam dvt t + gam vt n d + dvn n - vn t d) + h^2/2 w t d
            dfx[i, r] = -h * (gam * dvt * c - gam * vt * s * d - dvn * s - vn * c * d) + half * h * h * w * c * d
            dfy[i, r] = -h * (gam * dvt * s + gam * vt * c * d + dvn * c - vn * s * d) + half * h * h * w * s * d
            dtq[i, r] = -half * h * h * dvn
            dvx = dvx - h * w * c * d
            dvy = dvy - h * w * s * d
            vx = vx - h * w * s
            vy = vy + h * w * c
        sx = S(0.0)
        sy = S(0.0)
        dsx = S(0.0)
        dsy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            d = S(0.0)
            if k == l:
                d = one
            dq = dtq[k, r] - h * d * (cs[k, r] * sx + sn[k, r] * sy) + h * (-sn[k, r] * dsx + cs[k, r] * dsy)
            jac[k, l, r] = jac[k, l, r] - dq
            sx = sx + fx[k, r]
            sy = sy + fy[k, r]
            dsx = dsx + dfx[k, r]
            dsy = dsy + dfy[k, r]

    @wp.func(module=MOD)
    def drag_entry(nmx: S, nmy: S, nlx: S, nly: S, sxx: S, sxy: S, syy: S, diagonal: bool):
        """R_ml / h^3 = n_m^T S_m n_l + (1/3 if m == l else n_m.n_l / 2), for l <= m."""
        val = nmx * (sxx * nlx + sxy * nly) + nmy * (sxy * nlx + syy * nly)
        if diagonal:
            val = val + third
        else:
            val = val + half * (nmx * nlx + nmy * nly)
        return val

    @wp.func(module=MOD)
    def drag_matrix(c0: S, gam: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                    jac: wp.array3d(dtype=S), r: int):
        """jac[k, l] = c0 R_kl for k, l < n (closed form of the generalised drag matrix).

        R_kl = h^3 [ n_k.n_l / 2 (k != l) + delta_kl / 3 + n_k^T S_max(k,l) n_l ],
        S_m = sum_{i>m} (gam I + (1 - gam) n_i n_i^T)."""
        h3 = h * h * h
        axx = S(0.0)   # running suffix sums of n_i n_i^T over i > m
        axy = S(0.0)
        ayy = S(0.0)
        for j in range(n):
            m = n - 1 - j
            cnt = S(n - 1 - m)
            sxx = gam * cnt + (one - gam) * axx
            sxy = (one - gam) * axy
            syy = gam * cnt + (one - gam) * ayy
            nmx = -sn[m, r]
            nmy = cs[m, r]
            # row/column m against every l <= m: max(m, l) = m
            for l in range(m + 1):
                nlx = -sn[l, r]
                nly = cs[l, r]
                val = drag_entry(nmx, nmy, nlx, nly, sxx, sxy, syy, l == m)
                jac[m, l, r] = c0 * h3 * val
                jac[l, m, r] = c0 * h3 * val
            axx = axx + nmx * nmx
            axy = axy + nmx * nmy
            ayy = ayy + nmy * nmy

    @wp.func(module=MOD)
    def drag_jacobian(c0: S, gam: S, om: wp.array2d(dtype=S), u1x: S, u1y: S,
                      cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                      vt: wp.array2d(dtype=S), vn: wp.array2d(dtype=S),
                      fsx: wp.array2d(dtype=S), fsy: wp.array2d(dtype=S),
                      jac: wp.array3d(dtype=S), r: int):
        """jac[k, l] = c0 R_kl + D_kl, D = d(R omega + R_x u1)/d theta at fixed omega, in one O(N^2) pass.

        With P_i = gam I + (1 - gam) n_i n_i^T, S_m = sum_{i>m} P_i, F-sums s_k = sum_{i>k} F_i and
        E_l = h (1 - gam)(t_l vn_l + n_l vt_l) + h^2/2 omega_l t_l:
        D_kl = -h^2/2 vt_k d_kl + h d_kl t_k.s_k - h^3/2 omega_l n_k.t_l [l<k]
               - h^3 omega_l n_k^T S_max(k,l) t_l - h n_k.E_l [l>k].
        Needs fx, fy from ``drag`` at the same omega."""
        h2 = h * h
        h3 = h2 * h
        vx = u1x
        vy = u1y
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            vt[i, r] = vx * c + vy * s
            vn[i, r] = -vx * s + vy * c
            vx = vx - h * om[i, r] * s
            vy = vy + h * om[i, r] * c
        ax = S(0.0)
        ay = S(0.0)
        for j in range(n):
            k = n - 1 - j
            fsx[k, r] = ax
            fsy[k, r] = ay
            ax = ax + fx[k, r]
            ay = ay + fy[k, r]
        axx = S(0.0)   # running suffix sums of n_i n_i^T over i > m
        axy = S(0.0)
        ayy = S(0.0)
        g1 = one - gam
        for j in range(n):
            m = n - 1 - j
            cnt = S(n - 1 - m)
            sxx = gam * cnt + g1 * axx
            sxy = g1 * axy
            syy = gam * cnt + g1 * ayy
            nmx = -sn[m, r]
            nmy = cs[m, r]
            tmx = cs[m, r]
            tmy = sn[m, r]
            wm = om[m, r]
            # S_m t_m and E_m
            stmx = sxx * tmx + sxy * tmy
            stmy = sxy * tmx + syy * tmy
            emx = h * g1 * (tmx * vn[m, r] + nmx * vt[m, r]) + half * h2 * wm * tmx
            emy = h * g1 * (tmy * vn[m, r] + nmy * vt[m, r]) + half * h2 * wm * tmy
            for l in range(m + 1):
                nlx = -sn[l, r]
                nly = cs[l, r]
                rv = drag_entry(nmx, nmy, nlx, nly, sxx, sxy, syy, l == m)
                if l == m:
                    dmm = -half * h2 * vt[m, r] + h * (tmx * fsx[m, r] + tmy * fsy[m, r]) \
                        - h3 * wm * (nmx * stmx + nmy * stmy)
                    jac[m, m, r] = c0 * h3 * rv + dmm
                else:
                    tlx = cs[l, r]
                    tly = sn[l, r]
                    wl = om[l, r]
                    # k = m > l: n_m.t_l and n_m^T S_m t_l
                    dml = -half * h3 * wl * (nmx * tlx + nmy * tly) \
                        - h3 * wl * (nmx * (sxx * tlx + sxy * tly) + nmy * (sxy * tlx + syy * tly))
                    # k = l < m: n_l^T S_m t_m and n_l.E_m
                    dlm = -h3 * wm * (nlx * stmx + nly * stmy) - h * (nlx * emx + nly * emy)
                    jac[m, l, r] = c0 * h3 * rv + dml
                    jac[l, m, r] = c0 * h3 * rv + dlm
            axx = axx + nmx * nmx
            axy = axy + nmx * nmy
            ayy = ayy + nmy * nmy

    @wp.func(module=MOD)
    def elastic_grad(th: wp.array2d(dtype=S), cc: S, k: int, r: int):
        """dE/dtheta_k for E = sum (theta_j - theta_{j-1})^2 / (2h) + C theta_1^2 / 2."""
        g = S(0.0)
        if k > 0:
            g = g + (th[k, r] - th[k - 1, r]) / h
        if k < n - 1:
            g = g - (th[k + 1, r] - th[k, r]) / h
        if wp.static(CLAMP):
            if k == 0:
                g = g + cc * th[0, r]
        return g

    @wp.func(module=MOD)
    def add_stiffness(kel: S, cc: S, lx: S, ly: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      jac: wp.array3d(dtype=S), r: int):
        """Adds kel * (elastic Hessian), -lam . d^2 g/d theta^2 and the +-G blocks to jac."""
        kh = kel / h
        for k in range(n):
            d = h * (lx * cs[k, r] + ly * sn[k, r])
            if k > 0:
                d = d + kh
                jac[k, k - 1, r] = jac[k, k - 1, r] - kh
            if k < n - 1:
                d = d + kh
                jac[k, k + 1, r] = jac[k, k + 1, r] - kh
            if wp.static(CLAMP):
                if k == 0:
                    d = d + kel * cc
            jac[k, k, r] = jac[k, k, r] + d
            gx = -h * sn[k, r]
            gy = h * cs[k, r]
            jac[k, n, r] = -gx
            jac[k, n + 1, r] = -gy
            jac[n, k, r] = gx
            jac[n + 1, k, r] = gy
        jac[n, n, r] = zero
        jac[n, n + 1, r] = zero
        jac[n + 1, n, r] = zero
        jac[n + 1, n + 1, r] = zero

    @wp.func(module=MOD)
    def lu_factor(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), r: int):
        """In-place LU with partial pivoting of jac[:M, :M]; returns False on a zero pivot."""
        ok = bool(True)
        for k in range(M):
            p = int(k)
            best = wp.abs(jac[k, k, r])
            for i in range(k + 1, M):
                v = wp.abs(jac[i, k, r])
                if v > best:
                    best = v
                    p = i
            piv[k, r] = p
            if best == zero:
                ok = False
            else:
                if p != k:
                    for j in range(M):
                        tmp = jac[k, j, r]
                        jac[k, j, r] = jac[p, j, r]
                        jac[p, j, r] = tmp
                inv = one / jac[k, k, r]
                for i in range(k + 1, M):
                    f = jac[i, k, r] * inv
                    jac[i, k, r] = f
                    if f != zero:
                        for j in range(k + 1, M):
                            jac[i, j, r] = jac[i, j, r] - f * jac[k, j, r]
        return ok

    @wp.func(module=MOD)
    def lu_solve(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), x: wp.array2d(dtype=S), r: int):
        for k in range(M):
            p = piv[k, r]
            if p != k:
                tmp = x[k, r]
                x[k, r] = x[p, r]
                x[p, r] = tmp
        for i in range(M):
            acc = x[i, r]
            for j in range(i):
                acc = acc - jac[i, j, r] * x[j, r]
            x[i, r] = acc
        for ii in range(M):
            i = M - 1 - ii
            acc = x[i, r]
            for j in range(i + 1, M):
                acc = acc - jac[i, j, r] * x[j, r]
            x[i, r] = acc / jac[i, i, r]

    @wp.struct(None, module=MOD)
    class Chain:
        """Running state of the distal-end elimination (``eliminate_link``) and the last link's
        pivot inverse and coupling numbers (idd, ux, uy, gvx, gvy)."""
        p00: S
        p01: S
        p02: S
        p10: S
        p11: S
        p12: S
        s0: S
        s1: S
        s2: S
        g00: S
        g01: S
        g02: S
        g10: S
        g11: S
        g12: S
        f00: S
        f01: S
        f10: S
        f11: S
        q0: S
        q1: S
        c00: S
        c01: S
        c10: S
        c11: S
        idd: S
        ux: S
        uy: S
        gvx: S
        gvy: S
        wx: S
        wy: S
        ok: int

    @wp.func(module=MOD)
    def chain_start():
        """Elimination state beyond the distal end: dQ_N = d lam (free ends: 0)."""
        st = Chain()
        st.f00 = one
        st.f11 = one
        if wp.static(FREE):            # no distal force: dQ_N = 0
            st.f00 = zero
            st.f11 = zero
        st.ok = 1
        return st

    @wp.func(module=MOD)
    def eliminate(st: Chain, k: int, tx: S, ty: S, w: S, vtk: S, vnk: S, qx: S, qy: S,
                  c0: S, dcoef: S, kh: S, kcc: S, gam: S, gf: V4):
        """One link of ``chain_factor``: returns the state for link k-1, whose fields (idd, s0..s2,
        ux, uy, gvx, gvy, q0, q1, wx, wy) are link k's factor numbers (``eliminate_link`` stores
        them).  (tx, ty): its tangent, w its angular rate, (vtk, vnk) the velocity of node k
        relative to the flow in (t, n), (qx, qy) lam plus the drag forces of the links beyond k;
        kh = kel / h, kcc = kel * C."""
        h2 = h * h
        h3 = h2 * h
        g1 = gam - one
        nx = -ty
        ny = tx
        wx = h * (c0 * nx - dcoef * w * tx)
        wy = h * (c0 * ny - dcoef * w * ty)
        ftx = S(0.0)                  # flow: extra local terms of dF_k / d theta_k and d_k
        fty = S(0.0)
        fd = S(0.0)
        if wp.static(FLOW):
            gnx = gf[0] * nx + gf[1] * ny      # G n
            gny = gf[2] * nx + gf[3] * ny
            gtx = gf[0] * tx + gf[1] * ty      # G t
            gty = gf[2] * tx + gf[3] * ty
            wx = wx - h * dcoef * gnx
            wy = wy - h * dcoef * gny
            tgt = tx * gtx + ty * gty
            ngt = nx * gtx + ny * gty
            tgn = tx * gnx + ty * gny
            ngn = nx * gnx + ny * gny
            ftx = dcoef * half * h2 * (g1 * (nx * tgt + tx * ngt) + gam * tgn * tx + ngn * nx)
            fty = dcoef * half * h2 * (g1 * (ny * tgt + ty * ngt) + gam * tgn * ty + ngn * ny)
            fd = dcoef * third * h3 * (tgt - ngn)
        kd = S(0.0)
        ku = S(0.0)
        kl = S(0.0)
        if k > 0:
            kd = kd + kh
            kl = -kh
        if k < n - 1:
            kd = kd + kh
            ku = -kh
        if wp.static(CLAMP):
            if k == 0:
                kd = kd + kcc
        psim = st.s0 * wx + st.s1 * wy + st.s2
        pmx = st.p00 * wx + st.p01 * wy + st.p02
        pmy = st.p10 * wx + st.p11 * wy + st.p12
        dk = third * h3 * c0 + dcoef * (-half * h2 * vtk + h * (tx * qx + ty * qy)) + fd
        dd = dk + kd + ku * psim - h * (nx * pmx + ny * pmy)
        cz0 = half * h2 * nx + ku * st.s0 - h * (nx * st.p00 + ny * st.p10)
        cz1 = half * h2 * ny + ku * st.s1 - h * (nx * st.p01 + ny * st.p11)
        if dd == zero:             # a NaN pivot propagates: the caller flags it as non-finite
            st.ok = 0
            dd = one
        idd = one / dd
        s0 = -cz0 * idd
        s1 = -cz1 * idd
        s2 = -kl * idd
        r0 = -ku * st.q0 + h * (nx * st.f00 + ny * st.f10)
        r1 = -ku * st.q1 + h * (nx * st.f01 + ny * st.f11)
        q0 = r0 * idd
        q1 = r1 * idd
        ax = dcoef * (-h * g1 * (vnk * tx + vtk * nx) + half * h2 * w * tx) - half * h2 * c0 * nx
        ay = dcoef * (-h * g1 * (vnk * ty + vtk * ny) + half * h2 * w * ty) - half * h2 * c0 * ny
        ux = pmx + ax + ftx
        uy = pmy + ay + fty
        axx = -h * (gam * tx * tx + nx * nx)
        axy = -h * g1 * tx * ty
        ayy = -h * (gam * ty * ty + ny * ny)
        gvx = h * nx + st.g00 * wx + st.g01 * wy + st.g02
        gvy = h * ny + st.g10 * wx + st.g11 * wy + st.g12
        out = Chain()
        out.p00 = st.p00 + axx + ux * s0
        out.p10 = st.p10 + axy + uy * s0
        out.p01 = st.p01 + axy + ux * s1
        out.p11 = st.p11 + ayy + uy * s1
        out.p02 = ux * s2
        out.p12 = uy * s2
        out.f00 = st.f00 + ux * q0
        out.f01 = st.f01 + ux * q1
        out.f10 = st.f10 + uy * q0
        out.f11 = st.f11 + uy * q1
        out.g00 = st.g00 + gvx * s0
        out.g10 = st.g10 + gvy * s0
        out.g01 = st.g01 + gvx * s1
        out.g11 = st.g11 + gvy * s1
        out.g02 = gvx * s2
        out.g12 = gvy * s2
        out.c00 = st.c00 + gvx * q0
        out.c01 = st.c01 + gvx * q1
        out.c10 = st.c10 + gvy * q0
        out.c11 = st.c11 + gvy * q1
        out.s0 = s0
        out.s1 = s1
        out.s2 = s2
        out.q0 = q0
        out.q1 = q1
        out.idd = idd
        out.ux = ux
        out.uy = uy
        out.gvx = gvx
        out.gvy = gvy
        out.wx = wx
        out.wy = wy
        out.ok = st.ok
        return out

    @wp.func(module=MOD)
    def eliminate_link(st: Chain, k: int, tx: S, ty: S, w: S, vtk: S, vnk: S, qx: S, qy: S,
                       c0: S, dcoef: S, kh: S, kcc: S, gam: S, gf: V4, cf: wp.array3d(dtype=S), r: int):
        """``eliminate`` with link k's factor numbers stored into cf[:, k]."""
        out = eliminate(st, k, tx, ty, w, vtk, vnk, qx, qy, c0, dcoef, kh, kcc, gam, gf)
        ku = S(0.0)
        if k < n - 1:
            ku = -kh
        cf[0, k, r] = out.idd
        cf[1, k, r] = out.s0
        cf[2, k, r] = out.s1
        cf[3, k, r] = out.s2
        cf[4, k, r] = out.ux
        cf[5, k, r] = out.uy
        cf[6, k, r] = out.gvx
        cf[7, k, r] = out.gvy
        cf[8, k, r] = out.q0
        cf[9, k, r] = out.q1
        cf[10, k, r] = out.wx
        cf[11, k, r] = out.wy
        cf[12, k, r] = -h * ty
        cf[13, k, r] = h * tx
        cf[14, k, r] = ku
        return out

    @wp.func(module=MOD)
    def chain_finish(st: Chain, c0: S, dcoef: S, gf: V4, cf: wp.array3d(dtype=S), r: int):
        """Stores the 2x2 complement of the eliminated chain (free ends: of dQ_0 = (Phi_0 B) dx_1,
        B in cf[15, 4:8]); returns False on a zero pivot or a singular complement."""
        c00 = st.c00
        c01 = st.c01
        c10 = st.c10
        c11 = st.c11
        if wp.static(FREE):
            b00 = c0 - dcoef * gf[0]
            b01 = -dcoef * gf[1]
            b10 = -dcoef * gf[2]
            b11 = c0 - dcoef * gf[3]
            c00 = st.p00 * b00 + st.p01 * b10
            c01 = st.p00 * b01 + st.p01 * b11
            c10 = st.p10 * b00 + st.p11 * b10
            c11 = st.p10 * b01 + st.p11 * b11
            cf[15, 4, r] = b00
            cf[15, 5, r] = b01
            cf[15, 6, r] = b10
            cf[15, 7, r] = b11
        cf[15, 0, r] = c00
        cf[15, 1, r] = c01
        cf[15, 2, r] = c10
        cf[15, 3, r] = c11
        return st.ok == 1 and c00 * c11 - c01 * c10 != zero

    @wp.func(module=MOD)
    def chain_factor(c0: S, dcoef: S, kel: S, cc: S, lx: S, ly: S, gam: S, om: wp.array2d(dtype=S),
                     u1x: S, u1y: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                     fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                     vt: wp.array2d(dtype=S), vn: wp.array2d(dtype=S), cf: wp.array3d(dtype=S),
                     px: S, py: S, gf: V4, r: int):
        """O(N) factorisation of the step matrix [c0 R + dcoef D + kel K + geometric, -G^T; G, 0].

        The chain is eliminated from the distal end: with e_k = delta theta_k, dV_k the node-velocity
        increment (dV_1 = 0, dV_{k+1} = dV_k + w_k e_k) and dQ_k the increment of the force carried
        across node k+1 (distal force sums plus lam; dQ_N = d lam), each stage keeps
        e_{k+1} = Psi.(dV_{k+1}, e_k) + psi, dQ_k = Phi (dV_{k+1}, e_k) + phi and the tip displacement
        of the links beyond, so that one scalar pivot per link remains; d lam comes from a 2x2
        Schur complement.  dcoef = 1: exact Newton Jacobian at (theta, omega, lam) (needs fx, fy
        from ``drag``); dcoef = 0, kel = 0, c0 = 1: the rate system [R, -G^T; G, 0].  Stores 15
        numbers per link in cf[:, k] and the 2x2 complement in cf[15, 0:4].  No pivoting: the
        pivots are those of the (SPD at small steps) drag + elastic part; False on a zero pivot.
        Free ends: no lam (dQ_N = 0) and dW_1 = B dx_1 with B = c0 I - dcoef G; the complement
        stored is dQ_0 = (Phi_0 B) dx_1 (total force), and B goes to cf[15, 4:8].  Flow: node
        velocities are relative to u = G x (w_k and the local terms gain the G terms)."""
        vx = u1x
        vy = u1y
        ppx = px
        ppy = py
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            rv = rel_tn(vx, vy, ppx, ppy, c, s, gf)
            vt[i, r] = rv[0]
            vn[i, r] = rv[1]
            if wp.static(FLOW):
                ppx = ppx + h * c
                ppy = ppy + h * s
            vx = vx - h * om[i, r] * s
            vy = vy + h * om[i, r] * c
        qx = lx
        qy = ly
        st = chain_start()
        for j in range(n):
            k = n - 1 - j
            st = eliminate_link(st, k, cs[k, r], sn[k, r], om[k, r], vt[k, r], vn[k, r], qx, qy, c0, dcoef,
                                kel / h, kel * cc, gam, gf, cf, r)
            qx = qx + fx[k, r]
            qy = qy + fy[k, r]
        return chain_finish(st, c0, dcoef, gf, cf, r)

    @wp.func(module=MOD)
    def chain_solve(cf: wp.array3d(dtype=S), x: wp.array2d(dtype=S), r: int):
        """x <- step matrix^-1 x with the factors of ``chain_factor`` (O(N), two sweeps)."""
        phx = S(0.0)
        phy = S(0.0)
        ps = S(0.0)
        gx = S(0.0)
        gy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            ps = (x[k, r] - cf[14, k, r] * ps + cf[12, k, r] * phx + cf[13, k, r] * phy) * cf[0, k, r]
            phx = phx + cf[4, k, r] * ps
            phy = phy + cf[5, k, r] * ps
            gx = gx + cf[6, k, r] * ps
            gy = gy + cf[7, k, r] * ps
            x[k, r] = ps
        c00 = cf[15, 0, r]
        c01 = cf[15, 1, r]
        c10 = cf[15, 2, r]
        c11 = cf[15, 3, r]
        bx = x[n, r] - gx
        by = x[n + 1, r] - gy
        if wp.static(FREE):            # rows n, n+1: total-force balance, unknown dx_1
            bx = x[n, r] - phx
            by = x[n + 1, r] - phy
        det = c00 * c11 - c01 * c10
        dlx = (c11 * bx - c01 * by) / det
        dly = (c00 * by - c10 * bx) / det
        dvx = S(0.0)
        dvy = S(0.0)
        if wp.static(FREE):
            dvx = cf[15, 4, r] * dlx + cf[15, 5, r] * dly
            dvy = cf[15, 6, r] * dlx + cf[15, 7, r] * dly
        ep = S(0.0)
        for k in range(n):
            e = cf[1, k, r] * dvx + cf[2, k, r] * dvy + cf[3, k, r] * ep + x[k, r] \
                + cf[8, k, r] * dlx + cf[9, k, r] * dly
            x[k, r] = e
            dvx = dvx + cf[10, k, r] * e
            dvy = dvy + cf[11, k, r] * e
            ep = e
        x[n, r] = dlx
        x[n + 1, r] = dly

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
        """True if two non-adjacent segments, neither holding a driven end node, intersect at theta."""
        trig(th, cs, sn, r)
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

    @wp.func(module=MOD)
    def newton_sweep(refactor: bool, c0: S, cc: S, lx: S, ly: S, gam: S, u1x: S, tgx: S, tgy: S,
                     th: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S), cf: wp.array3d(dtype=S),
                     x: wp.array2d(dtype=S), r: int):
        """One Newton iteration of the driven chain in three passes over the links (the paper's
        physics: no flow, noise or free ends), theta updated in place.  Forward: the tip velocity
        and the end-to-end constraint.  Backward: node velocities rebuilt from the tip
        (V_k = V_{k+1} - h omega_k n_k), drag, residual of link k, and (refactor) the link's
        elimination (``eliminate_link``), consumed at once by the back substitution, so that neither
        the residual nor the drag forces are stored.  Forward: the update.  The same matrix and
        residual as drag + chain_factor + chain_solve, summed in another order.
        Returns (max |d theta|, max |theta|, sum of the corrections, lam + d lam, ok)."""
        h2 = h * h
        kh = one / h
        vx = u1x
        vy = S(0.0)
        sx = S(0.0)
        sy = S(0.0)
        for i in range(n):             # half-angle forms: two transcendentals per link and pass
            t = th[i, r]
            q = wp.sin(half * t)
            sv = two * q * wp.cos(half * t)
            w = c0 * t + bvec[i, r]
            vx = vx - h * w * sv
            vy = vy + h * w * (one - two * q * q)
            sx = sx + two * q * q
            sy = sy + sv
        gf = V4(zero, zero, zero, zero)
        st = chain_start()
        qx = lx
        qy = ly
        ps = S(0.0)
        phx = S(0.0)
        phy = S(0.0)
        gx = S(0.0)
        gy = S(0.0)
        tk = th[n - 1, r]
        tnext = S(0.0)
        for j in range(n):
            k = n - 1 - j
            q = wp.sin(half * tk)
            sv = two * q * wp.cos(half * tk)
            c = one - two * q * q
            w = c0 * tk + bvec[k, r]
            vx = vx + h * w * sv
            vy = vy - h * w * c
            vt = vx * c + vy * sv
            vn = -vx * sv + vy * c
            fx = -h * (gam * vt * c - vn * sv) + half * h2 * w * sv
            fy = -h * (gam * vt * sv + vn * c) - half * h2 * w * c
            tprev = S(0.0)
            eg = S(0.0)
            if k > 0:
                tprev = th[k - 1, r]
                eg = (tk - tprev) * kh
            if k < n - 1:
                eg = eg - (tnext - tk) * kh
            if wp.static(CLAMP):
                if k == 0:
                    eg = eg + cc * tk
            xk = -half * h2 * vn - third * h2 * h * w + h * (-sv * qx + c * qy) - eg
            ku = S(0.0)
            if k < n - 1:
                ku = -kh
            if refactor:
                st = eliminate_link(st, k, c, sv, w, vt, vn, qx, qy, c0, one, kh, cc, gam, gf, cf, r)
                ps = (xk - ku * ps - h * sv * phx + h * c * phy) * st.idd
                phx = phx + st.ux * ps
                phy = phy + st.uy * ps
                gx = gx + st.gvx * ps
                gy = gy + st.gvy * ps
            else:
                ps = (xk - ku * ps + cf[12, k, r] * phx + cf[13, k, r] * phy) * cf[0, k, r]
                phx = phx + cf[4, k, r] * ps
                phy = phy + cf[5, k, r] * ps
                gx = gx + cf[6, k, r] * ps
                gy = gy + cf[7, k, r] * ps
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        ok = bool(True)
        if refactor:
            ok = chain_finish(st, c0, one, gf, cf, r)
        c00 = cf[15, 0, r]
        c01 = cf[15, 1, r]
        c10 = cf[15, 2, r]
        c11 = cf[15, 3, r]
        bx = h * sx - tgx - gx
        by = -(h * sy - tgy) - gy
        det = c00 * c11 - c01 * c10
        dlx = (c11 * bx - c01 * by) / det
        dly = (c00 * by - c10 * bx) / det
        dvx = S(0.0)
        dvy = S(0.0)
        ep = S(0.0)
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)           # NaN-propagating (wp.max drops a NaN operand)
        for k in range(n):
            e = cf[1, k, r] * dvx + cf[2, k, r] * dvy + cf[3, k, r] * ep + x[k, r] \
                + cf[8, k, r] * dlx + cf[9, k, r] * dly
            dvx = dvx + cf[10, k, r] * e
            dvy = dvy + cf[11, k, r] * e
            ep = e
            tn = th[k, r] + e
            th[k, r] = tn
            dmax = wp.max(dmax, wp.abs(e))
            tmax = wp.max(tmax, wp.abs(tn))
            dsum = dsum + e
        return dmax, tmax, dsum + dlx + dly, V2(lx + dlx, ly + dly), ok

    @wp.func(module=MOD)
    def constraint(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), th: wp.array2d(dtype=S), r: int):
        """(shortening h sum 2 sin^2(theta/2), lateral offset h sum sin theta)."""
        sx = S(0.0)
        sy = S(0.0)
        for i in range(n):
            q = wp.sin(half * th[i, r])
            sx = sx + two * q * q
            sy = sy + sn[i, r]
        return V2(h * sx, h * sy)

    @wp.func(module=MOD)
    def rate_solve(th: wp.array2d(dtype=S), bu: S, a: S, cc: S, gam: S,
                   om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                   fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                   res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                   jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), px: S, py: S, gf: V4,
                   ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """Instantaneous solve at state theta: om <- d theta/dt, returns (f0x, f0y, fNx, fNy, ok).

        [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], one step of iterative
        refinement with the residual evaluated by the O(N) drag recursion.  Free ends: the unknowns
        are omega and the velocity of x_1, the last rows the total-force balance (lam = 0)."""
        u1x = S((one - a) * bu)
        u1y = S(0.0)
        if wp.static(FREE):
            u1x = zero
        trig(th, cs, sn, r)
        if wp.static(CONTACT):
            contact_gradient(cs, sn, ctc, cpar, r)
        for k in range(n):
            om[k, r] = zero
        ok = bool(True)
        if wp.static(CHAIN):
            ok = chain_factor(one, zero, zero, zero, zero, zero, gam, om, u1x, u1y, cs, sn, fx, fy, tq, res, jac,
                              px, py, gf, r)
        else:
            drag_matrix(one, gam, cs, sn, jac, r)
            add_stiffness(zero, zero, zero, zero, cs, sn, jac, r)
            ok = lu_factor(jac, piv, r)
        lx = S(0.0)
        ly = S(0.0)
        for sweep in range(2):
            # residual of the current (omega, lam)
            fsum = drag(om, u1x, u1y, gam, cs, sn, fx, fy, tq, res, px, py, gf, r)
            for k in range(n):
                x[k, r] = -(res[k, r] + elastic_grad(th, cc, k, r) - h * (-sn[k, r] * lx + cs[k, r] * ly))
                if wp.static(CONTACT):
                    x[k, r] = x[k, r] - ctc[4, k, r]
            if wp.static(FREE):
                x[n, r] = -fsum[0]
                x[n + 1, r] = -fsum[1]
            else:
                gxo = S(0.0)
                gyo = S(0.0)
                for k in range(n):
                    gxo = gxo - h * sn[k, r] * om[k, r]
                    gyo = gyo + h * cs[k, r] * om[k, r]
                x[n, r] = -(gxo + two * bu)
                x[n + 1, r] = -gyo
            if ok:
                if wp.static(CHAIN):
                    chain_solve(jac, x, r)
                else:
                    lu_solve(jac, piv, x, r)
            for k in range(n):
                om[k, r] = om[k, r] + x[k, r]
            if wp.static(FREE):
                u1x = u1x + x[n, r]
                u1y = u1y + x[n + 1, r]
            else:
                lx = lx + x[n, r]
                ly = ly + x[n + 1, r]
        fs = drag(om, u1x, u1y, gam, cs, sn, fx, fy, tq, res, px, py, gf, r)
        return V4(-fs[0] - lx, -fs[1] - ly, lx, ly), ok

    @wp.func(module=MOD)
    def newton_passes(refactor: bool, c0: S, ccr: S, lx: S, ly: S, gm: S, u1s: S, tx: S, ty: S, px: S, py: S,
                      bxs: S, bys: S, srx: S, sry: S, gf: V4, th: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S),
                      om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                      dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                      res: wp.array2d(dtype=S), x: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                      piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """One Newton iteration in separate passes (every solver and effect; ``newton_sweep`` is the
        fused form of the chain's): trig, drag, residual, constraint, (refactor) the Jacobian and its
        factors, the solve, theta updated in place; the force (or free-end) correction is left in
        x[n:n+2].  Returns (max |correction|, max |theta|, sum of the corrections, ok)."""
        trig(th, cs, sn, r)
        for i in range(n):
            om[i, r] = c0 * th[i, r] + bvec[i, r]
        v0x = u1s
        v0y = S(0.0)
        if wp.static(FREE):
            v0x = c0 * px + bxs
            v0y = c0 * py + bys
        fsum = drag(om, v0x, v0y, gm, cs, sn, fx, fy, tq, res, px, py, gf, r)
        if wp.static(CONTACT):
            contact_gradient(cs, sn, ctc, cpar, r)
        for i in range(n):
            x[i, r] = -(res[i, r] + elastic_grad(th, ccr, i, r) - h * (-sn[i, r] * lx + cs[i, r] * ly))
            if wp.static(THERMAL):
                x[i, r] = x[i, r] + dtq[i, r]
            if wp.static(CONTACT):
                x[i, r] = x[i, r] - ctc[4, i, r]
        if wp.static(FREE):
            x[n, r] = -(fsum[0] + srx)    # total force on the filament vanishes
            x[n + 1, r] = -(fsum[1] + sry)
        else:
            gv = constraint(cs, sn, th, r)
            x[n, r] = gv[0] - tx          # x_{N+1} - x_1 = 1 - shortening: residual sign as G
            x[n + 1, r] = -(gv[1] - ty)
        ok = bool(True)
        if refactor:
            if wp.static(CHAIN):
                ok = chain_factor(c0, one, one, ccr, lx, ly, gm, om, v0x, v0y, cs, sn, fx, fy,
                                  dfx, dfy, jac, px, py, gf, r)
            elif wp.static(CLOSED_D):
                drag_jacobian(c0, gm, om, u1s, zero, cs, sn, fx, fy, dfx, dfy, tq, dtq, jac, r)
            else:
                drag_matrix(c0, gm, cs, sn, jac, r)
                for l in range(n):
                    drag_dtheta(om, u1s, zero, gm, l, cs, sn, fx, fy, dfx, dfy, dtq, jac, r)
            if wp.static(not CHAIN):
                add_stiffness(one, ccr, lx, ly, cs, sn, jac, r)
                if wp.static(CONTACT):
                    add_contact_hessian(cs, sn, ctc, cpar, jac, r)
                ok = lu_factor(jac, piv, r)
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)          # NaN-propagating (wp.max drops a NaN operand)
        if ok:
            if wp.static(CHAIN):
                chain_solve(jac, x, r)
            else:
                lu_solve(jac, piv, x, r)
            for i in range(n):
                th[i, r] = th[i, r] + x[i, r]
                dmax = wp.max(dmax, wp.abs(x[i, r]))
                tmax = wp.max(tmax, wp.abs(th[i, r]))
                dsum = dsum + x[i, r]
            if wp.static(FREE):
                dmax = wp.max(dmax, wp.max(wp.abs(x[n, r]), wp.abs(x[n + 1, r])))
            dsum = dsum + x[n, r] + x[n + 1, r]
        return dmax, tmax, dsum, ok

    @wp.kernel(module="unique", module_options=UNIQUE)
    def init(th: wp.array2d(dtype=S), x1: wp.array2d(dtype=S), xs: wp.array3d(dtype=S), flw: wp.array(dtype=S),
             spd: wp.array(dtype=S), bu: wp.array(dtype=S), a: wp.array(dtype=S),
             cc: wp.array(dtype=S), gam: wp.array(dtype=S), lam: wp.array3d(dtype=S), g0: wp.array2d(dtype=S),
             hist: wp.array3d(dtype=S), status: wp.array(dtype=int),
             om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
             fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
             res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
             jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S)):
        """History slot 0 <- theta(0), lam <- contact force at t = 0, g0 <- constraint at t = 0."""
        r = wp.tid()
        b = bu[r]
        if wp.static(PROT):
            b = b * spd[0]
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        f, ok = rate_solve(th, b, a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv,
                           x1[0, r], x1[1, r], gf, ctc, cpar, r)
        for i in range(n):
            hist[0, i, r] = th[i, r]
        xs[0, 0, r] = x1[0, r]
        xs[0, 1, r] = x1[1, r]
        for j in range(H):
            lam[j, 0, r] = f[2]
            lam[j, 1, r] = f[3]
        gv = constraint(cs, sn, th, r)
        g0[0, r] = gv[0]
        g0[1, r] = gv[1]
        status[r] = OK
        if not ok:
            status[r] = SINGULAR

    @wp.kernel(module="unique", module_options=UNIQUE)
    def advance(step_begin: int, step_end: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S), spd: wp.array(dtype=S),
                x1: wp.array2d(dtype=S), xs: wp.array3d(dtype=S), flw: wp.array(dtype=S), kt: S,
                rseed: wp.array(dtype=int),
                cder: wp.array2d(dtype=S), cpred: wp.array2d(dtype=S), order: wp.array(dtype=int),
                bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S), gam: wp.array(dtype=S),
                tfin: wp.array(dtype=S), g0: wp.array2d(dtype=S), max_newton: int, newton_rtol: S, newton_keep: S,
                th: wp.array2d(dtype=S), hist: wp.array3d(dtype=S), lam: wp.array3d(dtype=S),
                status: wp.array(dtype=int), iters: wp.array(dtype=int),
                om: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S),
                cpar: wp.array(dtype=S)):
        """Advance every live run from grid point step_begin to step_end (BDF-k + Newton).

        Step s goes from tau[s] to tau[s+1]; cder[s, j] are the BDF derivative weights on
        (theta_{s+1}, theta_s, theta_{s-1}, ...) in tau units, cpred[s, j] the predictor weights on
        (theta_s, theta_{s-1}, ...), order[s] the number of history points used by cpred."""
        r = wp.tid()
        if status[r] != OK:
            return
        T = tfin[r]
        b = bu[r]
        gm = gam[r]
        ccr = cc[r]
        u1x = (one - a[r]) * b
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        px = S(0.0)
        py = S(0.0)
        bxs = S(0.0)
        bys = S(0.0)
        srx = S(0.0)
        sry = S(0.0)
        for s in range(step_begin, step_end):
            k = order[s]
            c0 = cder[s, 0] / T
            # predictor and the history part of the derivative
            for i in range(n):
                p = S(0.0)
                q = S(0.0)
                for j in range(k):
                    slot = (s - j) % H
                    p = p + cpred[s, j] * hist[slot, i, r]
                    q = q + cder[s, j + 1] * hist[slot, i, r]
                th[i, r] = p
                bvec[i, r] = q / T
            # contact force: extrapolate on the same weights
            lx = S(0.0)
            ly = S(0.0)
            for j in range(k):
                slot = (s - j) % H
                lx = lx + cpred[s, j] * lam[slot, 0, r]
                ly = ly + cpred[s, j] * lam[slot, 1, r]
            tx = g0[0, r] + two * b * T * tau[s + 1]
            u1s = u1x
            if wp.static(PROT):
                tx = g0[0, r] + two * b * T * dsp[s + 1]
                u1s = u1x * spd[s + 1]
            ty = g0[1, r]
            # node-1 position (needed by the flow) and, for free ends, its predictor and history
            # derivative
            if wp.static(FLOW and not FREE):
                px = x1[0, r] + (one - a[r]) * b * T * tau[s + 1]
                if wp.static(PROT):
                    px = x1[0, r] + (one - a[r]) * b * T * dsp[s + 1]
                py = x1[1, r]
            if wp.static(FREE):
                px = S(0.0)
                py = S(0.0)
                bxs = S(0.0)
                bys = S(0.0)
                for j in range(k):
                    slot = (s - j) % H
                    px = px + cpred[s, j] * xs[slot, 0, r]
                    py = py + cpred[s, j] * xs[slot, 1, r]
                    bxs = bxs + cder[s, j + 1] * xs[slot, 0, r] / T
                    bys = bys + cder[s, j + 1] * xs[slot, 1, r] / T
            if wp.static(THERMAL):
                # Brownian forces of this step, on the orientation at its start (Ito): per segment
                # F = sqrt(2 kT h / dt) (sqrt(gam) xi_1 t + xi_2 n), moment about its first node
                # sqrt(2 kT / dt) h^1.5 (xi_2 / 2 + xi_3 / sqrt 12); dtq <- generalised force
                rng = wp.rand_init(rseed[r], s)
                dt = T * (tau[s + 1] - tau[s])
                af = wp.sqrt(two * kt * h / dt)
                am = wp.sqrt(two * kt / dt) * h * wp.sqrt(h)
                sg = wp.sqrt(gm)
                srx = S(0.0)
                sry = S(0.0)
                slot0 = s % H
                for j in range(n):
                    kk = n - 1 - j
                    c = wp.cos(hist[slot0, kk, r])
                    sv = wp.sin(hist[slot0, kk, r])
                    x1n = S(wp.randn(rng))
                    x2n = S(wp.randn(rng))
                    x3n = S(wp.randn(rng))
                    dtq[kk, r] = am * (half * x2n + isq12 * x3n) + h * (-sv * srx + c * sry)
                    srx = srx + af * (sg * x1n * c - x2n * sv)
                    sry = sry + af * (sg * x1n * sv + x2n * c)
            converged = bool(False)
            it = int(0)
            dprev = S(0.0)
            rate = S(1.0)
            if wp.static(REUSE_FIRST):
                rate = zero
            while it < max_newton and not converged:
                # simplified Newton: keep the step's factors while the corrections contract fast
                # enough (carrying them to the next step was measured slower: more iterations)
                refactor = it == 0 or rate > newton_keep or not wp.static(REUSE)
                dmax = S(0.0)
                tmax = S(tiny)
                dsum = S(0.0)
                ok = bool(True)
                if wp.static(FUSED):
                    dmax, tmax, dsum, lam2, ok = newton_sweep(refactor, c0, ccr, lx, ly, gm, u1s, tx, ty,
                                                              th, bvec, jac, x, r)
                    lx = lam2[0]
                    ly = lam2[1]
                else:
                    dmax, tmax, dsum, ok = newton_passes(refactor, c0, ccr, lx, ly, gm, u1s, tx, ty, px, py, bxs,
                                                         bys, srx, sry, gf, th, bvec, om, cs, sn, fx, fy, tq, dfx,
                                                         dfy, dtq, res, x, jac, piv, ctc, cpar, r)
                    if wp.static(FREE):
                        px = px + x[n, r]
                        py = py + x[n + 1, r]
                    else:
                        lx = lx + x[n, r]
                        ly = ly + x[n + 1, r]
                if not ok:
                    status[r] = SINGULAR
                    return
                it = it + 1
                if it > 1:
                    rate = dmax / wp.max(dprev, S(tiny))
                dprev = dmax
                if dmax <= newton_rtol * tmax:
                    converged = True
                if not wp.isfinite(dsum) or not wp.isfinite(lx) or not wp.isfinite(ly) or not wp.isfinite(px + py):
                    status[r] = NONFINITE
                    return
            iters[r] = wp.max(iters[r], it)
            if not converged:
                status[r] = NEWTON
                return
            if wp.static(CONTACT):
                if interior_crossing(th, cs, sn, ctc, r):
                    status[r] = CROSSED
                    return
            slot = (s + 1) % H
            for i in range(n):
                hist[slot, i, r] = th[i, r]
            lam[slot, 0, r] = lx
            lam[slot, 1, r] = ly
            if wp.static(FREE):
                xs[slot, 0, r] = px
                xs[slot, 1, r] = py

    @wp.kernel(module="unique", module_options=UNIQUE)
    def record(step: int, slot_out: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S), spd: wp.array(dtype=S),
               bu: wp.array(dtype=S), a: wp.array(dtype=S),
               cc: wp.array(dtype=S), gam: wp.array(dtype=S), tfin: wp.array(dtype=S), x1: wp.array2d(dtype=S),
               hist: wp.array3d(dtype=S), status: wp.array(dtype=int), xs: wp.array3d(dtype=S),
               flw: wp.array(dtype=S), q_out: wp.array3d(dtype=S), f_out: wp.array3d(dtype=S),
               th: wp.array2d(dtype=S), om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
               fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
               res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
               jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S),
               cpar: wp.array(dtype=S)):
        """q_out[r, slot_out] <- (x_1, y_1, theta_1, alpha_2..alpha_N) at grid point ``step``; f_out <- forces."""
        r = wp.tid()
        if status[r] != OK:
            nan = S(wp.nan)
            for i in range(M):
                q_out[r, slot_out, i] = nan
            for i in range(4):
                f_out[r, slot_out, i] = nan
            return
        slot = step % H
        for i in range(n):
            th[i, r] = hist[slot, i, r]
        t = tfin[r] * tau[step]
        b = bu[r]
        if wp.static(PROT):
            t = tfin[r] * dsp[step]        # the proximal end has moved (1 - a) Bu t_final D(tau)
            b = bu[r] * spd[step]
        q_out[r, slot_out, 0] = x1[0, r] + (one - a[r]) * bu[r] * t
        q_out[r, slot_out, 1] = x1[1, r]
        if wp.static(FREE):
            q_out[r, slot_out, 0] = xs[slot, 0, r]
            q_out[r, slot_out, 1] = xs[slot, 1, r]
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        q_out[r, slot_out, 2] = th[0, r]
        for i in range(1, n):
            q_out[r, slot_out, i + 2] = th[i, r] - th[i - 1, r]
        if wp.static(FORCES):
            f, ok = rate_solve(th, b, a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv,
                               q_out[r, slot_out, 0], q_out[r, slot_out, 1], gf, ctc, cpar, r)
            for i in range(4):
                if ok:
                    f_out[r, slot_out, i] = f[i]
                else:                          # singular rate system at this state: no force to report
                    f_out[r, slot_out, i] = S(wp.nan)
        else:
            for i in range(4):
                f_out[r, slot_out, i] = S(wp.nan)

    if ONCHIP:
        @wp.func(module=MOD)
        def sget(slot: int):
            return wp.static(ACC_S)(slot, 0, 0, zero, 0)

        @wp.func(module=MOD)
        def sset(slot: int, v: S):
            wp.static(ACC_S)(slot, 0, 0, v, 1)

        @wp.func(module=MOD)
        def fget(c: int, k: int):
            return S(wp.static(ACC_F)(c * n + k, BOFF, COFF, F(0.0), 0))

        @wp.func(module=MOD)
        def fset(c: int, k: int, v: S):
            wp.static(ACC_F)(c * n + k, BOFF, COFF, F(v), 1)

        @wp.func(module=MOD)
        def tget(th: wp.array2d(dtype=S), i: int, r: int):
            if wp.static(SG):
                return th[i, r]
            else:
                return sget(i)

        @wp.func(module=MOD)
        def tset(th: wp.array2d(dtype=S), i: int, r: int, v: S):
            if wp.static(SG):
                th[i, r] = v
            else:
                sset(i, v)

        @wp.func(module=MOD)
        def bget(bv: wp.array2d(dtype=S), i: int, r: int):
            if wp.static(SG):
                return bv[i, r]
            else:
                return sget(n + i)

        @wp.func(module=MOD)
        def bset(bv: wp.array2d(dtype=S), i: int, r: int, v: S):
            if wp.static(SG):
                bv[i, r] = v
            else:
                sset(n + i, v)

        @wp.func(module=MOD)
        def fwd_link(t: S, bk: S, c0: S, acc: V4, cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S), k: int, r: int):
            """Link k's terms of the tip velocity and the constraint sums at angle t (the first pass
            of ``newton_sweep``), its half-angle sines kept in cq, csv."""
            q = wp.sin(half * t)
            sv = two * q * wp.cos(half * t)
            w = c0 * t + bk
            cq[k, r] = q
            csv[k, r] = sv
            return V4(acc[0] - h * w * sv, acc[1] + h * w * (one - two * q * q), acc[2] + two * q * q, acc[3] + sv)

        @wp.func(module=MOD)
        def newton_onchip(refactor: bool, c0: S, cc: S, lx: S, ly: S, gam: S, u1x: S, tgx: S, tgy: S, cm: V4,
                          th: wp.array2d(dtype=S), bv: wp.array2d(dtype=S), r: int, sums: V4,
                          cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S)):
            """``newton_sweep`` on the on-chip scratch: theta in slots 0..n-1, b in n..2n-1; the
            factors (idd, s0, s1, ux, uy, gvx, gvy, q0, q1, wx, wy, h nx, h ny) and x in the F section; the 2x2 complement cm in registers (returned, refreshed when ``refactor``).
            Trig cache (layouts "-t"): sums = (tip velocity, constraint sums) at theta, from the
            predictor or the previous update pass, cq, csv the half-angle sines of theta; the update
            pass returns them at the new theta.
            Returns (max |d theta|, max |theta|, sum of the corrections, lam + d lam, ok, cm, sums)."""
            h2 = h * h
            kh = one / h
            vx = u1x
            vy = S(0.0)
            sx = S(0.0)
            sy = S(0.0)
            if wp.static(TC):
                vx = sums[0]
                vy = sums[1]
                sx = sums[2]
                sy = sums[3]
            else:
                for i in range(n):
                    t = tget(th, i, r)
                    q = wp.sin(half * t)
                    sv = two * q * wp.cos(half * t)
                    w = c0 * t + bget(bv, i, r)
                    vx = vx - h * w * sv
                    vy = vy + h * w * (one - two * q * q)
                    sx = sx + two * q * q
                    sy = sy + sv
            gf = V4(zero, zero, zero, zero)
            st = chain_start()
            qx = lx
            qy = ly
            ps = S(0.0)
            phx = S(0.0)
            phy = S(0.0)
            gx = S(0.0)
            gy = S(0.0)
            tk = tget(th, n - 1, r)
            tnext = S(0.0)
            for j in range(n):
                k = n - 1 - j
                q = S(0.0)
                sv = S(0.0)
                if wp.static(TC):
                    q = cq[k, r]
                    sv = csv[k, r]
                else:
                    q = wp.sin(half * tk)
                    sv = two * q * wp.cos(half * tk)
                c = one - two * q * q
                w = c0 * tk + bget(bv, k, r)
                vx = vx + h * w * sv
                vy = vy - h * w * c
                vt = vx * c + vy * sv
                vn = -vx * sv + vy * c
                fx = -h * (gam * vt * c - vn * sv) + half * h2 * w * sv
                fy = -h * (gam * vt * sv + vn * c) - half * h2 * w * c
                tprev = S(0.0)
                eg = S(0.0)
                if k > 0:
                    tprev = tget(th, k - 1, r)
                    eg = (tk - tprev) * kh
                if k < n - 1:
                    eg = eg - (tnext - tk) * kh
                if wp.static(CLAMP):
                    if k == 0:
                        eg = eg + cc * tk
                xk = -half * h2 * vn - third * h2 * h * w + h * (-sv * qx + c * qy) - eg
                ku = S(0.0)
                if k < n - 1:
                    ku = -kh
                if refactor or wp.static(LEAN):
                    st = eliminate(st, k, c, sv, w, vt, vn, qx, qy, c0, one, kh, cc, gam, gf)
                    fset(IDD, k, st.idd)
                    fset(S0, k, st.s0)
                    fset(S1, k, st.s1)
                    fset(Q0, k, st.q0)
                    fset(Q1, k, st.q1)
                    fset(WX, k, st.wx)
                    fset(WY, k, st.wy)
                    if wp.static(not LEAN):
                        fset(UX, k, st.ux)
                        fset(UY, k, st.uy)
                        fset(GVX, k, st.gvx)
                        fset(GVY, k, st.gvy)
                        fset(HNX, k, -h * sv)
                        fset(HNY, k, h * c)
                    ps = (xk - ku * ps - h * sv * phx + h * c * phy) * st.idd
                    phx = phx + st.ux * ps
                    phy = phy + st.uy * ps
                    gx = gx + st.gvx * ps
                    gy = gy + st.gvy * ps
                else:
                    ps = (xk - ku * ps + fget(HNX, k) * phx + fget(HNY, k) * phy) * fget(IDD, k)
                    phx = phx + fget(UX, k) * ps
                    phy = phy + fget(UY, k) * ps
                    gx = gx + fget(GVX, k) * ps
                    gy = gy + fget(GVY, k) * ps
                fset(XV, k, ps)
                qx = qx + fx
                qy = qy + fy
                tnext = tk
                tk = tprev
            ok = bool(True)
            cmat = cm
            if refactor or wp.static(LEAN):
                ok = st.ok == 1 and st.c00 * st.c11 - st.c01 * st.c10 != zero
                cmat = V4(st.c00, st.c01, st.c10, st.c11)
            bx = h * sx - tgx - gx
            by = -(h * sy - tgy) - gy
            det = cmat[0] * cmat[3] - cmat[1] * cmat[2]
            dlx = (cmat[3] * bx - cmat[1] * by) / det
            dly = (cmat[0] * by - cmat[2] * bx) / det
            dvx = S(0.0)
            dvy = S(0.0)
            ep = S(0.0)
            dmax = S(0.0)
            tmax = S(tiny)
            dsum = S(0.0)           # NaN-propagating (wp.max drops a NaN operand)
            acc = V4(u1x, zero, zero, zero)
            for k in range(n):
                idd = fget(IDD, k)
                s2 = S(0.0)
                if k > 0:
                    s2 = kh * idd
                e = fget(S0, k) * dvx + fget(S1, k) * dvy + s2 * ep + fget(XV, k) \
                    + fget(Q0, k) * dlx + fget(Q1, k) * dly
                dvx = dvx + fget(WX, k) * e
                dvy = dvy + fget(WY, k) * e
                ep = e
                tn = tget(th, k, r) + e
                tset(th, k, r, tn)
                if wp.static(TC):
                    acc = fwd_link(tn, bget(bv, k, r), c0, acc, cq, csv, k, r)
                dmax = wp.max(dmax, wp.abs(e))
                tmax = wp.max(tmax, wp.abs(tn))
                dsum = dsum + e
            return dmax, tmax, dsum + dlx + dly, V2(lx + dlx, ly + dly), ok, cmat, acc

        @wp.kernel(module="unique", module_options={**UNIQUE, "block_dim": B})
        def advance_onchip(step_begin: int, step_end: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S),
                           spd: wp.array(dtype=S), x1: wp.array2d(dtype=S), xs: wp.array3d(dtype=S),
                           flw: wp.array(dtype=S), kt: S, rseed: wp.array(dtype=int),
                           cder: wp.array2d(dtype=S), cpred: wp.array2d(dtype=S), order: wp.array(dtype=int),
                           bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S),
                           gam: wp.array(dtype=S), tfin: wp.array(dtype=S), g0: wp.array2d(dtype=S),
                           max_newton: int, newton_rtol: S, newton_keep: S,
                           th: wp.array2d(dtype=S), hist: wp.array3d(dtype=S), lam: wp.array3d(dtype=S),
                           status: wp.array(dtype=int), iters: wp.array(dtype=int),
                           om: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S), cs: wp.array2d(dtype=S),
                           sn: wp.array2d(dtype=S), fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                           tq: wp.array2d(dtype=S), dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S),
                           dtq: wp.array2d(dtype=S), res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                           jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S),
                           cpar: wp.array(dtype=S)):
            """``advance`` (fused chain, the paper's physics) with a run's per-link working set in
            on-chip scratch for all the steps of the launch; same arguments as ``advance`` (the
            global scratch arrays are not touched; the history ring and lam stay global).  Launch
            with block_dim = k.block."""
            reserve = wp.tile_empty(shape=(WORDS,), dtype=wp.float64, storage="shared")   # noqa: F841
            r = wp.tid()
            if status[r] != OK:
                return
            T = tfin[r]
            b = bu[r]
            gm = gam[r]
            ccr = cc[r]
            u1x = (one - a[r]) * b
            for s in range(step_begin, step_end):
                k = order[s]
                c0 = cder[s, 0] / T
                u1s = u1x
                if wp.static(PROT):
                    u1s = u1x * spd[s + 1]
                sums = V4(u1s, zero, zero, zero)
                for i in range(n):
                    p = S(0.0)
                    q = S(0.0)
                    for j in range(k):
                        slot = (s - j) % H
                        p = p + cpred[s, j] * hist[slot, i, r]
                        q = q + cder[s, j + 1] * hist[slot, i, r]
                    tset(th, i, r, p)
                    bset(bvec, i, r, q / T)
                    if wp.static(TC):
                        sums = fwd_link(p, q / T, c0, sums, cs, sn, i, r)
                lx = S(0.0)
                ly = S(0.0)
                for j in range(k):
                    slot = (s - j) % H
                    lx = lx + cpred[s, j] * lam[slot, 0, r]
                    ly = ly + cpred[s, j] * lam[slot, 1, r]
                tx = g0[0, r] + two * b * T * tau[s + 1]
                if wp.static(PROT):
                    tx = g0[0, r] + two * b * T * dsp[s + 1]
                ty = g0[1, r]
                converged = bool(False)
                it = int(0)
                dprev = S(0.0)
                rate = S(1.0)
                if wp.static(REUSE_FIRST):
                    rate = zero
                cm = V4(zero, zero, zero, zero)
                while it < max_newton and not converged:
                    refactor = it == 0 or rate > newton_keep or not wp.static(REUSE)
                    dmax, tmax, dsum, lam2, ok, cm, sums = newton_onchip(refactor, c0, ccr, lx, ly, gm, u1s, tx, ty,
                                                                         cm, th, bvec, r, sums, cs, sn)
                    lx = lam2[0]
                    ly = lam2[1]
                    if not ok:
                        status[r] = SINGULAR
                        return
                    it = it + 1
                    if it > 1:
                        rate = dmax / wp.max(dprev, S(tiny))
                    dprev = dmax
                    if dmax <= newton_rtol * tmax:
                        converged = True
                    if not wp.isfinite(dsum) or not wp.isfinite(lx) or not wp.isfinite(ly):
                        status[r] = NONFINITE
                        return
                iters[r] = wp.max(iters[r], it)
                if not converged:
                    status[r] = NEWTON
                    return
                slot = (s + 1) % H
                for i in range(n):
                    hist[slot, i, r] = tget(th, i, r)
                lam[slot, 0, r] = lx
                lam[slot, 1, r] = ly

    class Kernels:
        pass

    k = Kernels()
    k.init, k.advance, k.record, k.scalar, k.n, k.contact = init, advance, record, S, n, CONTACT
    k.storage, k.block, k.layout = storage, block, layout
    if ONCHIP:
        k.advance = advance_onchip
    return k
