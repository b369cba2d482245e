"""Each 3D term's Jacobian blocks (kernels/terms3d) against central differences of the term itself,
on the CPU device: the link drag (own blocks in the Newton chart and the rate form, the velocity
blocks), the joint moment of bending and twist (both neighbours' blocks, twist_ratio != 1, a joint
past pi/2), the clamp, and the held-twist row.  The unknown of a link moves its tangent by
dt = dphi x t and its angular velocity by d omega = c0 dphi - omega x dphi / 2 (Newton chart) or
d omega = dphi (rate form); a rotation dphi of link k acts as P_k <- exp(dphi) P_k."""
import numpy as np
import pytest
import warp as wp

from warp_filament import reference3d as R3
from warp_filament.kernels import probe3d
from warp_filament.kernels import rod3d as K3

IN, OUT = probe3d.TERM_INPUTS, probe3d.TERM_OUTPUTS
EPS = 1e-6


@pytest.fixture(scope="module")
def kernels():
    return K3.build(5, "float64", probe=True)


def terms(k, **inp):
    """{output name: array} of ``probe_terms`` at the inputs (TERM_INPUTS names)."""
    flat = np.zeros(probe3d.N_INPUTS)
    for key, v in inp.items():
        v = np.atleast_1d(np.asarray(v, dtype=np.float64))
        flat[IN[key]:IN[key] + v.size] = v
    out = wp.zeros(probe3d.N_OUTPUTS, dtype=wp.float64, device="cpu")
    wp.launch(k.probe_terms, dim=1, inputs=[wp.array(flat, dtype=wp.float64, device="cpu"), out], device="cpu")
    o = out.numpy()
    return {key: o[i:i + m].reshape((3, 3) if m == 9 else (m,)) for key, (i, m) in OUT.items()}


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def unit(v):
    return v / np.linalg.norm(v)


def base(rng, **over):
    """A generic input set: unit tangent, angular velocity, node velocity, drag and chart numbers,
    two link quaternions whose joint is bent past pi/2, a clamp."""
    qa = R3.qexp(rng.normal(0, 0.7, 3))
    qb = R3.qmul(qa, R3.qexp(np.array([0.3, 1.2, -1.1])))      # |psi| ~ 1.7 > pi/2
    d = dict(t=unit(rng.normal(size=3)), w=rng.normal(size=3), v=rng.normal(size=3), gm=0.6, zeta=0.05, c0=30.0,
             chart=1.0, qa=qa, qb=qb, prev=np.zeros(3), tr=0.7, q0=R3.qexp(rng.normal(0, 0.5, 3)), cc=2.0)
    d.update(over)
    return d


@pytest.mark.parametrize("chart", [1.0, 0.0])
def test_drag_blocks_are_the_derivatives_of_the_drag(kernels, chart):
    """CF, CT, B (own unknown) and AF, AT (node velocity) against differences of (F, tau) and of
    h omega x t."""
    rng = np.random.default_rng(1)
    d = base(rng, chart=chart)
    o = terms(kernels, **d)
    t, w, c0, h = d["t"], d["w"], d["c0"], 1.0 / 5
    for c in range(3):
        e = np.eye(3)[c]
        dt = np.cross(e, t) if chart else np.zeros(3)
        dw = c0 * e - 0.5 * np.cross(w, e) if chart else e
        pp, pm = terms(kernels, **{**d, "t": t + EPS * dt, "w": w + EPS * dw}), \
            terms(kernels, **{**d, "t": t - EPS * dt, "w": w - EPS * dw})
        for key, blk in (("f", "CF"), ("tq", "CT")):
            fd = (pp[key] - pm[key]) / (2 * EPS)
            np.testing.assert_allclose(o[blk][:, c], fd, rtol=0, atol=1e-8 * (1 + np.abs(fd).max()))
        fd = h * (np.cross(w + EPS * dw, t + EPS * dt) - np.cross(w - EPS * dw, t - EPS * dt)) / (2 * EPS)
        np.testing.assert_allclose(o["B"][:, c], fd, rtol=0, atol=1e-9)
        vp, vm = terms(kernels, **{**d, "v": d["v"] + EPS * e}), terms(kernels, **{**d, "v": d["v"] - EPS * e})
        for key, blk in (("f", "AF"), ("tq", "AT")):
            np.testing.assert_allclose(o[blk][:, c], (vp[key] - vm[key]) / (2 * EPS), rtol=0, atol=1e-9)
    assert np.abs(o["CF"]).max() > 0 and np.abs(o["CT"]).max() > 0      # the blocks are not trivially zero


@pytest.mark.parametrize("tr, tol", [(1.0, 1e-7), (0.7, 1e-7), (1.4, 1e-7), (0.3, 1e-7)])
def test_joint_blocks_are_the_derivatives_of_the_joint_moment(kernels, tr, tol):
    """E0 (rotating link k) and Em (rotating link k-1) against differences of -m_k at a joint bent
    past pi/2 (the continued branch kept: prev is the joint itself), for equal and unequal bend and
    twist stiffness (the derivative of J_r^{-1}(psi) K psi and the turn of link k-1's frame)."""
    rng = np.random.default_rng(2)
    d = base(rng, tr=tr)
    o0 = terms(kernels, **d)
    d["prev"] = o0["phw"] * 0 + R3.qlog(R3.qmul(R3.qconj(d["qa"]), d["qb"]))    # the branch of this joint
    o = terms(kernels, **d)
    for c in range(3):
        e = EPS * np.eye(3)[c]
        for blk, key in (("E0", "qb"), ("Em", "qa")):
            qp, qm = R3.qmul(R3.qexp(e), d[key]), R3.qmul(R3.qexp(-e), d[key])
            fd = -(terms(kernels, **{**d, key: qp})["m"] - terms(kernels, **{**d, key: qm})["m"]) / (2 * EPS)
            np.testing.assert_allclose(o[blk][:, c], fd, rtol=0, atol=tol * np.abs(fd).max())
    assert np.linalg.norm(R3.qlog(R3.qmul(R3.qconj(d["qa"]), d["qb"]))) > np.pi / 2


def test_clamp_block_and_twist_row_are_derivatives(kernels):
    """The clamp's block against differences of -C log P_1 under P_1 <- exp(dphi) P_1; the held-twist
    row against differences of omega . t (Newton chart and rate form)."""
    rng = np.random.default_rng(3)
    for chart in (1.0, 0.0):
        d = base(rng, chart=chart)
        o = terms(kernels, **d)
        t, w, c0 = d["t"], d["w"], d["c0"]
        for c in range(3):
            e = np.eye(3)[c]
            if chart:
                qp, qm = R3.qmul(R3.qexp(EPS * e), d["q0"]), R3.qmul(R3.qexp(-EPS * e), d["q0"])
                fd = (terms(kernels, **{**d, "q0": qp})["clamp"] - terms(kernels, **{**d, "q0": qm})["clamp"]) / (2 * EPS)
                np.testing.assert_allclose(o["clamp_block"][:, c], fd, rtol=0, atol=1e-8)
            dt = np.cross(e, t) if chart else np.zeros(3)
            dw = c0 * e - 0.5 * np.cross(w, e) if chart else e
            fd = (np.dot(w + EPS * dw, t + EPS * dt) - np.dot(w - EPS * dw, t - EPS * dt)) / (2 * EPS)
            assert abs(o["twist_row"][c] - fd) < 1e-8 * (1 + abs(fd))
    np.testing.assert_allclose(o["clamp"], -d["cc"] * R3.qlog(d["q0"]), rtol=1e-12, atol=1e-14)
