"""Each physical term of the kernels alone (``kernels/terms``), evaluated through a small test kernel on
the CPU in float64: its residual against the model (model.md) and its Jacobian against central finite
differences; and the compatibility rules, which come from the effects registry.

Finite differences: every perturbed state is one run of the same launch (run 0 the state itself,
runs 1 + 2j and 2 + 2j the state -+ EPS e_j)."""
import numpy as np
import pytest
import warp as wp

import warp_filament.kernels as K
from warp_filament.kernels.context import Ctx
from warp_filament.kernels.newton import make_torques
from warp_filament.kernels.terms.clamp import make_clamp
from warp_filament.kernels.terms.contact import make_contact
from warp_filament.kernels.terms.drag import make_drag
from warp_filament.kernels.terms.drive import make_drive
from warp_filament.kernels.terms.elasticity import make_elasticity
from warp_filament.kernels.terms.flow import make_flow
from warp_filament.kernels.terms.thermal import make_thermal
from warp_filament import effects
from warp_filament.engine import simulate
from warp_filament.options import Numerics, Physics, RunParams
from warp_filament.reference import steric
from warp_filament.scene import Scene, SceneError

N, EPS, GAM = 7, 1e-6, 0.5
F64 = wp.float64
A2, A3 = wp.array2d(dtype=F64), wp.array3d(dtype=F64)
rng = np.random.default_rng(4)
THETA = np.cumsum(rng.normal(0.0, 0.4, N))


def ctx(n=N, **switches):
    sw = dict(flow=False, protocol=False, clamp=False, closed_jacobian=True)
    sw.update(switches)
    return Ctx(n, "float64", K.variant_module(n=n, precision="float64", test_terms=1, **sw), **sw)


def fd_states(x):
    """(1 + 2 len(x), len(x)): x, then x -+ EPS e_j for each j."""
    m = len(x)
    out = np.repeat(x[None, :], 1 + 2 * m, axis=0)
    for j in range(m):
        out[1 + 2 * j, j] -= EPS
        out[2 + 2 * j, j] += EPS
    return out


def fd(values):
    """Central differences from per-run values (runs, ...) of ``fd_states``: d value / d x_j in the
    last axis."""
    m = (values.shape[0] - 1) // 2
    return np.stack([(values[2 + 2 * j] - values[1 + 2 * j]) / (2 * EPS) for j in range(m)], axis=-1)


def arr(x):
    """[component, run] device array from a (runs, ...) numpy array."""
    return wp.array(np.ascontiguousarray(np.moveaxis(np.asarray(x, dtype=np.float64), 0, -1)), dtype=F64,
                    device="cpu")


def host(a):
    return np.moveaxis(a.numpy(), -1, 0)


def zeros(*shape):
    return wp.zeros(shape, dtype=F64, device="cpu")


def test_drag_residual_and_jacobian():
    """drag(): (R omega + R_x u_1)_k against a quadrature of RFT over each rigid segment (model.md: F_i,
    tau_i about x_i, the torque of the segments beyond k about x_k); the closed-form drag matrix R is
    d out / d omega, symmetric positive definite; D = d out / d theta at fixed omega (closed form and
    the column-wise reference) against central differences."""
    c = ctx()
    d = make_drag(c, make_flow(c))
    drag, dmat, djac, dcol = d.drag, d.drag_matrix, d.drag_jacobian, d.drag_dtheta
    n = N

    @wp.kernel(module="unique")
    def kern(th: A2, om: A2, u: wp.array(dtype=F64), cs: A2, sn: A2, fx: A2, fy: A2, tq: A2, out: A2, tot: A2,
             vt: A2, vn: A2, fsx: A2, fsy: A2, dfx: A2, dfy: A2, dtq: A2, jd: A3, jr: A3, jc: A3):
        r = wp.tid()
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])
        gf = wp.vec4d(F64(0.0), F64(0.0), F64(0.0), F64(0.0))
        f = drag(om, u[0], u[1], F64(GAM), cs, sn, fx, fy, tq, out, F64(0.0), F64(0.0), gf, r)
        tot[0, r] = f[0]
        tot[1, r] = f[1]
        djac(F64(0.0), F64(GAM), om, u[0], u[1], cs, sn, fx, fy, vt, vn, fsx, fsy, jd, r)
        dmat(F64(1.0), F64(GAM), cs, sn, jr, r)
        for l in range(n):
            dcol(om, u[0], u[1], F64(GAM), l, cs, sn, fx, fy, dfx, dfy, dtq, jc, r)

    omega = rng.normal(0.0, 3.0, N)
    u1 = np.array([0.7, -0.4])
    x = np.concatenate([THETA, omega])
    st = fd_states(x)
    runs = len(st)
    v = [zeros(N, runs) for _ in range(13)]          # cs, sn, fx, fy, tq, out, vt, vn, fsx, fsy, dfx, dfy, dtq
    out, tot = v[5], zeros(2, runs)
    jd, jr, jc = zeros(N, N, runs), zeros(N, N, runs), zeros(N, N, runs)
    wp.launch(kern, dim=runs, inputs=[arr(st[:, :N]), arr(st[:, N:]), wp.array(u1, dtype=F64, device="cpu"),
                                      *v[:6], tot, *v[6:], jd, jr, jc], device="cpu")
    o = host(out)
    # RFT quadrature (Gauss-Legendre, exact for the linear velocity along a segment)
    h = 1.0 / N
    t = np.stack([np.cos(THETA), np.sin(THETA)], -1)
    nn = np.stack([-np.sin(THETA), np.cos(THETA)], -1)
    vel = u1 + np.concatenate([[0.0 * u1], np.cumsum(h * omega[:, None] * nn, 0)[:-1]])
    sg, wg = np.polynomial.legendre.leggauss(4)
    s, wgt = h * (sg + 1) / 2, h * wg / 2
    F, tau = np.zeros((N, 2)), np.zeros(N)
    for i in range(N):
        for si, wi in zip(s, wgt):
            ui = vel[i] + si * omega[i] * nn[i]
            f = -(GAM * (ui @ t[i]) * t[i] + (ui @ nn[i]) * nn[i])
            F[i] += wi * f
            tau[i] += wi * si * (t[i][0] * f[1] - t[i][1] * f[0])
    want = np.array([-(tau[k] + h * (nn[k] @ F[k + 1:].sum(0))) for k in range(N)])   # torque of k..N about x_k
    np.testing.assert_allclose(o[0], want, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(host(tot)[0], F.sum(0), rtol=1e-12, atol=1e-14)
    derivs = fd(o)                                   # (N, 2N): d out / d (theta, omega)
    R = host(jr)[0]
    np.testing.assert_allclose(R, R.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(R) > 0)
    np.testing.assert_allclose(derivs[:, N:], R, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(host(jd)[0], derivs[:, :N], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(host(jc)[0], derivs[:, :N], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("clamp", [0.0, 37.0])
def test_joint_torques_elasticity_and_clamp(clamp):
    """The composed joint torques (elasticity alone, and with the clamp term): torque = dE/dtheta of
    E = sum_j (theta_j - theta_{j-1})^2 / (2h) + C theta_1^2 / 2 (central differences of E), both
    summation orders; stiffness + coupling = d torque / d theta."""
    c = ctx(clamp=clamp > 0)
    terms = [make_elasticity(c)] + ([make_clamp(c)] if clamp > 0 else [])
    tq = make_torques(c, terms)
    torque, torque_fused, stiff, coupling = tq.torque, tq.torque_fused, tq.stiffness, tq.coupling
    n, h = N, 1.0 / N

    @wp.kernel(module="unique")
    def kern(th: A2, cc: F64, g: A2, gf: A2, kk: A3):
        r = wp.tid()
        for k in range(n):
            g[k, r] = torque(th, cc, k, r)
            tprev = F64(0.0)
            tnext = F64(0.0)
            if k > 0:
                tprev = th[k - 1, r]
            if k < n - 1:
                tnext = th[k + 1, r]
            gf[k, r] = torque_fused(k, th[k, r], tprev, tnext, cc)
            kh = F64(1.0) / F64(h)
            kk[k, k, r] = stiff(F64(0.0), k, kh, cc)
            kl, ku = coupling(k, kh)
            if k > 0:
                kk[k, k - 1, r] = kl
            if k < n - 1:
                kk[k, k + 1, r] = ku

    st = fd_states(THETA)
    runs = len(st)
    g, gf, kk = zeros(N, runs), zeros(N, runs), zeros(N, N, runs)
    wp.launch(kern, dim=runs, inputs=[arr(st), clamp, g, gf, kk], device="cpu")

    def energy(th):
        return np.sum(np.diff(th) ** 2) / (2 * h) + clamp * th[0] ** 2 / 2

    grad = np.array([(energy(st[2 + 2 * j]) - energy(st[1 + 2 * j])) / (2 * EPS) for j in range(N)])
    np.testing.assert_allclose(host(g)[0], grad, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(host(gf)[0], host(g)[0], rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(host(kk)[0], fd(host(g)), rtol=1e-7, atol=1e-6)


def test_end_constraint_and_its_gradient():
    """drive.constraint: (shortening, lateral offset) = (1 - (x_{N+1} - x_1).e_x, (x_{N+1} - x_1).e_y)
    from the nodes, and dg/dtheta_k = (h sin theta_k, h cos theta_k) = the -G, G blocks of the step
    matrix (central differences)."""
    c = ctx()
    constraint, n = make_drive(c).constraint, N

    @wp.kernel(module="unique")
    def kern(th: A2, cs: A2, sn: A2, g: A2):
        r = wp.tid()
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])
        v = constraint(cs, sn, th, r)
        g[0, r] = v[0]
        g[1, r] = v[1]

    st = fd_states(THETA)
    runs = len(st)
    g = zeros(2, runs)
    wp.launch(kern, dim=runs, inputs=[arr(st), zeros(N, runs), zeros(N, runs), g], device="cpu")
    e2e = np.array([np.cos(THETA).sum(), np.sin(THETA).sum()]) / N
    np.testing.assert_allclose(host(g)[0], [1.0 - e2e[0], e2e[1]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fd(host(g)), np.stack([np.sin(THETA), np.cos(THETA)]) / N, rtol=1e-7, atol=1e-10)


def test_flow_drag_on_the_relative_velocity():
    """drag with the flow on: the segment forces and moments equal a quadrature of RFT on the
    velocity relative to u = G x along each segment (model.md with the flow); a filament turning
    rigidly with a rotational flow (V = G x, omega = the flow's rate) feels no drag."""
    c = ctx(flow=True)
    drag, n = make_drag(c, make_flow(c)).drag, N

    @wp.kernel(module="unique")
    def kern(th: A2, om: A2, u: wp.array(dtype=F64), g4: wp.array(dtype=F64), cs: A2, sn: A2, fx: A2, fy: A2,
             tq: A2, out: A2):
        r = wp.tid()
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])
        gf = wp.vec4d(g4[0], g4[1], g4[2], g4[3])
        drag(om, u[0], u[1], F64(GAM), cs, sn, fx, fy, tq, out, u[2], u[3], gf, r)

    h = 1.0 / N
    t = np.stack([np.cos(THETA), np.sin(THETA)], -1)
    nn = np.stack([-np.sin(THETA), np.cos(THETA)], -1)
    x1 = np.array([0.2, -0.5])
    nodes = x1 + np.concatenate([[0 * x1], np.cumsum(h * t, 0)])
    G_rand, G_rot = np.array([[0.3, 1.1], [-0.2, -0.3]]), np.array([[0.0, -0.8], [0.8, 0.0]])
    for G, omega, u1 in ((G_rand, rng.normal(0, 2, N), np.array([0.4, 0.9])), (G_rot, np.full(N, 0.8), G_rot @ x1)):
        fx, fy, tq, out = (zeros(N, 1) for _ in range(4))
        wp.launch(kern, dim=1, inputs=[arr(THETA[None]), arr(omega[None]), wp.array(np.r_[u1, x1], dtype=F64),
                                       wp.array(G.reshape(4), dtype=F64), zeros(N, 1), zeros(N, 1), fx, fy, tq,
                                       out], device="cpu")
        vel = u1 + np.concatenate([[0.0 * u1], np.cumsum(h * omega[:, None] * nn, 0)[:-1]])
        sg, wg = np.polynomial.legendre.leggauss(4)
        F, tau = np.zeros((N, 2)), np.zeros(N)
        for i in range(N):
            for si, wi in zip(h * (sg + 1) / 2, h * wg / 2):
                w = vel[i] + si * omega[i] * nn[i] - G @ (nodes[i] + si * t[i])
                f = -(GAM * (w @ t[i]) * t[i] + (w @ nn[i]) * nn[i])
                F[i] += wi * f
                tau[i] += wi * si * (t[i][0] * f[1] - t[i][1] * f[0])
        np.testing.assert_allclose(np.stack([host(fx)[0], host(fy)[0]], -1), F, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(host(tq)[0], tau, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(host(out)[0], 0.0, atol=1e-14)


def _contact_state(n=14, reach=0.05):
    """A curl whose tail comes back near its head: several node-segment pairs inside the range."""
    th = np.linspace(0.0, 2 * np.pi * 1.15, n) + 0.02 * np.sin(np.arange(n))   # line and end pairs
    h = 1.0 / n
    nodes = np.concatenate([[[0.0, 0.0]], np.cumsum(h * np.stack([np.cos(th), np.sin(th)], -1), 0)])
    u, _ = steric(nodes, reach, 1.0)
    assert u > 0
    return th


def test_contact_energy_gradient_and_hessian():
    """contact.prepare: U equals the independent reference (reference.steric) and its gradient
    ctc[4] = dU/dtheta (central differences of U); contact.jacobian adds d^2U/dtheta^2 (central
    differences of the gradient)."""
    n, reach, eps_c = 14, 0.05, 1.0
    c = ctx(n=n)
    ct = make_contact(c)
    prep, hess = ct.prepare, ct.jacobian

    @wp.kernel(module="unique")
    def kern(th: A2, cs: A2, sn: A2, ctc: A3, cpar: wp.array(dtype=F64), u: A2, grad: A2, jac: A3):
        r = wp.tid()
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])
        u[0, r] = prep(cs, sn, ctc, cpar, r)
        for k in range(n):
            grad[k, r] = ctc[4, k, r]
        hess(cs, sn, ctc, cpar, jac, r)

    th = _contact_state(n, reach)
    st = fd_states(th)
    runs = len(st)
    u, grad, jac = zeros(1, runs), zeros(n, runs), zeros(n, n, runs)
    wp.launch(kern, dim=runs, inputs=[arr(st), zeros(n, runs), zeros(n, runs), zeros(5, n + 1, runs),
                                      wp.array([reach, eps_c], dtype=F64), u, grad, jac], device="cpu")
    h = 1.0 / n
    nodes = np.concatenate([[[0.0, 0.0]], np.cumsum(h * np.stack([np.cos(th), np.sin(th)], -1), 0)])
    np.testing.assert_allclose(host(u)[0, 0], steric(nodes, reach, eps_c)[0], rtol=1e-12)
    g = host(grad)[0]
    assert np.abs(g).max() > 1.0
    np.testing.assert_allclose(g, fd(host(u))[0], rtol=1e-6, atol=1e-6 * np.abs(g).max())
    H = host(jac)[0]
    np.testing.assert_allclose(H, H.T, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(H, fd(host(grad)), rtol=1e-5, atol=1e-6 * np.abs(H).max())


def test_thermal_forces_have_the_drag_covariance():
    """thermal.draw: the generalised Brownian forces (torques conjugate to theta, total force conjugate
    to x_1) of a step of length dt have covariance 2 kT / dt times the free filament's resistance
    matrix (fluctuation-dissipation), assembled from drag(): sample of 60000 streams, each entry to 4 %
    of the geometric mean of its variances."""
    n, kt, dt, runs = 4, 0.01, 1e-3, 60000
    c = ctx(n=n)
    draw = make_thermal(c).draw
    drag = make_drag(c, make_flow(c)).drag
    th = THETA[:n]

    @wp.kernel(module="unique")
    def kern(hist: A3, dtq: A2, tot: A2):
        r = wp.tid()
        sr = draw(r + 11, 3, F64(dt), F64(kt), F64(GAM), hist, 0, dtq, r)
        tot[0, r] = sr[0]
        tot[1, r] = sr[1]

    @wp.kernel(module="unique")
    def resist(th: A2, om: A2, u: A2, cs: A2, sn: A2, fx: A2, fy: A2, tq: A2, out: A2, tot: A2):
        r = wp.tid()
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])
        f = drag(om, u[0, r], u[1, r], F64(GAM), cs, sn, fx, fy, tq, out, F64(0.0), F64(0.0),
                 wp.vec4d(F64(0.0), F64(0.0), F64(0.0), F64(0.0)), r)
        tot[0, r] = -f[0]
        tot[1, r] = -f[1]

    hist = wp.array(np.repeat(th[None, :, None], runs, axis=2), dtype=F64, device="cpu")
    dtq, tot = zeros(n, runs), zeros(2, runs)
    wp.launch(kern, dim=runs, inputs=[hist, dtq, tot], device="cpu")
    sample = np.concatenate([host(dtq), host(tot)], axis=1)            # (runs, n + 2)
    unit = np.eye(n + 2)                                                 # resistance: columns at unit rates
    o, t2 = zeros(n, n + 2), zeros(2, n + 2)
    wp.launch(resist, dim=n + 2, inputs=[arr(np.repeat(th[None], n + 2, 0)), arr(unit[:, :n]), arr(unit[:, n:]),
                                         *(zeros(n, n + 2) for _ in range(5)), o, t2], device="cpu")
    R = np.concatenate([host(o), host(t2)], axis=1).T
    np.testing.assert_allclose(R, R.T, atol=1e-14)
    want = 2 * kt / dt * R
    got = np.cov(sample.T)
    scale = np.sqrt(np.outer(np.diag(want), np.diag(want)))
    assert np.all(np.abs(got - want) < 0.04 * scale)               # each entry, relative to its variances


# ------------------------------------------------------------------ the rules come from the registry

RULES = [
    (dict(bu=10.0, kt=1e-3), "thermal.kt: [thermal] needs integrator.scheme = 'bdf1' (Brownian increments of "
                             "implicit Euler)"),
    (dict(bu=10.0, kt=1e-3, scheme="bdf1", solver="dense"), "thermal.kt needs integrator.solver = 'chain'"),
    (dict(bu=10.0, contact_range=0.01), "contact.range: [contact] needs integrator.solver = 'dense' (the steric "
                                        "forces couple distant links, which the chain elimination cannot take)"),
    (dict(bu=10.0, contact_strength=2.0), "contact.strength: [contact] needs integrator.solver = 'dense'"),
    (dict(bu=10.0, shear=1.0, solver="dense"), "flow.shear needs integrator.solver = 'chain'"),
    (dict(bu=10.0, extension=1.0, solver="dense"), "flow.extension needs integrator.solver = 'chain'"),
    (dict(bu=0.0, ends="free", t_final=1.0, solver="dense"), "drive.ends = 'free' needs integrator.solver = 'chain'"),
    (dict(bu=10.0, shear=1.0, contact_range=0.01), "contact.range: [contact] needs integrator.solver = 'dense'"),
    (dict(bu=0.0, ends="free", t_final=1.0, kt=1e-3, solver="dense"), "thermal.kt: [thermal] needs integrator.scheme"),
]


@pytest.mark.parametrize("fields, message", RULES)
def test_scenes_breaking_a_rule_are_refused_with_the_message(fields, message):
    """The messages of the tree before the registry (7dd3486), the same for every case here."""
    with pytest.raises(SceneError) as e:
        Scene(**fields)
    assert str(e.value).startswith(message)


def test_engine_and_builder_apply_the_same_rules():
    th, x1 = np.cumsum(np.full((1, 8), 1e-3), axis=1), np.zeros((1, 2))
    args = (th, x1, RunParams(10.0, 0.0, 0.0, 0.5, 0.09))
    with pytest.raises(SceneError, match=r"^flow needs integrator.solver = 'chain'$"):
        simulate(*args, numerics=Numerics(solver="dense"), physics=Physics(flow=((0.0, 1.0), (0.0, 0.0))), device="cpu")
    with pytest.raises(SceneError, match=r"^contact.range: \[contact\] needs integrator.solver = 'dense'"):
        simulate(*args, physics=Physics(contact=(0.01, 1.0)), device="cpu")
    with pytest.raises(SceneError, match=r"^thermal.kt: \[thermal\] needs integrator.scheme = 'bdf1'"):
        simulate(*args, physics=Physics(kt=1e-3), device="cpu")
    with pytest.raises(ValueError, match=r"^contact.range: \[contact\] needs integrator.solver = 'dense'"):
        K.build(8, contact=True)
    with pytest.raises(ValueError, match=r"^drive.ends = 'free' needs integrator.solver = 'chain'"):
        K.build(8, free=True, solver="dense")


def test_a_registry_entry_alone_adds_a_rule_a_switch_and_a_schema_key(monkeypatch):
    """The scene checks, the engine's switches and the fused-sweep choice read the registry: an
    extra entry needing bdf1 and the dense solver refuses a scene that turns it on, appears in the
    switches and keeps the batch off the fused sweep."""
    extra = effects.Effect("test effect", "[clamp] c", "clamp", "test", "tests/test_terms.py",
                           on=lambda kw: bool(kw["clamp_on"]), scene_on=lambda s: s.clamp is not None,
                           key=lambda scene=None: "clamp.c", fusable=False,
                           needs=(effects.Need("scheme", ("bdf1",), "{key} needs bdf1 (test)"),))
    monkeypatch.setattr(effects, "EFFECTS", effects.EFFECTS + (extra,))
    with pytest.raises(SceneError, match=r"^clamp.c needs bdf1 \(test\)$"):
        Scene(bu=10.0, clamp=1.0)
    assert Scene(bu=10.0, clamp=1.0, scheme="bdf1").clamp == 1.0
    on = effects.switches(clamp_on=True)
    assert on["clamp"] and not effects.fusable("chain", on) and effects.fusable("chain", effects.switches(clamp_on=False))
