"""The uniform body force (``[body_force] fx, fy``, ``kernels/terms/body.py``): its generalised force and
Jacobian against the model and finite differences, a free straight filament sedimenting at the
resistive-force-theory speed (broadside f / eta_perp, edgewise f / eta_par), and a driven,
buckling filament under the force solved alike by the chain and the dense LU (CPU device)."""
import numpy as np
import pytest
import warp as wp

import warp_filament.kernels as K
from warp_filament import effects
from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.kernels.context import Ctx
from warp_filament.kernels.terms.body import make_body
from warp_filament.options import Numerics, Physics, RunParams, SaveAt
from warp_filament.scene import Scene, scene_from_dict

N, EPS = 7, 1e-6
F64 = wp.float64
FORCE = (0.7, -1.3)


def _term_values(theta):
    """(Q (runs, N): the body term's right-hand-side contribution, J (runs, N, N): its Jacobian
    contribution) for states theta (runs, N), through a test kernel on the CPU."""
    sw = dict(flow=False, protocol=False, clamp=False, closed_jacobian=True)
    ctx = Ctx(N, "float64", K.variant_module(n=N, precision="float64", test_body=1, **sw), **sw)
    body = make_body(ctx)
    A2, A3 = wp.array2d(dtype=F64), wp.array3d(dtype=F64)

    @wp.kernel(module=ctx.module)
    def probe(cs: A2, sn: A2, dtq: A2, ctc: A3, cpar: wp.array(dtype=F64), q: A2, jac: A3):
        r = wp.tid()
        for k in range(N):
            q[k, r] = body.residual(F64(0.0), k, cs, sn, dtq, ctc, cpar, r)
        body.jacobian(cs, sn, ctc, cpar, jac, r)

    runs = theta.shape[0]
    dev = "cpu"
    cs = wp.array(np.cos(theta).T.copy(), dtype=F64, device=dev)
    sn = wp.array(np.sin(theta).T.copy(), dtype=F64, device=dev)
    q = wp.zeros((N, runs), dtype=F64, device=dev)
    jac = wp.zeros((N + 2, N + 2, runs), dtype=F64, device=dev)
    cpar = wp.array(np.r_[0.0, 0.0, FORCE], dtype=F64, device=dev)
    wp.launch(probe, dim=runs, inputs=[cs, sn, wp.zeros((N, runs), dtype=F64, device=dev),
                                       wp.zeros((1, 1, 1), dtype=F64, device=dev), cpar, q, jac], device=dev)
    return q.numpy().T, np.moveaxis(jac.numpy(), -1, 0)[:, :N, :N]


def test_generalised_force_is_the_work_rate_and_its_jacobian_matches_finite_differences():
    """Q_k = d/d omega_k of the power sum_j h f . v_mid,j (each link's midpoint velocity with x_1
    fixed), and -dQ/dtheta (the residual's Jacobian) against central differences of Q."""
    theta = np.cumsum(np.random.default_rng(3).normal(0.0, 0.5, N))
    states = np.repeat(theta[None], 1 + 2 * N, axis=0)
    for j in range(N):
        states[1 + 2 * j, j] -= EPS
        states[2 + 2 * j, j] += EPS
    q, jac = _term_values(states)
    h = 1.0 / N
    f = np.array(FORCE)
    nrm = np.stack([-np.sin(theta), np.cos(theta)], axis=1)            # link normals (N, 2)
    # the power of the force: link j's midpoint moves with h sum_{k<j} n_k w_k + h/2 n_j w_j
    expected = np.array([h * h * (np.count_nonzero(np.arange(N) > k) + 0.5) * nrm[k] @ f for k in range(N)])
    np.testing.assert_allclose(q[0], expected, rtol=1e-13, atol=1e-15)
    fd = np.stack([(q[2 + 2 * j] - q[1 + 2 * j]) / (2 * EPS) for j in range(N)], axis=1)   # dQ_k / dtheta_j
    np.testing.assert_allclose(jac[0], -fd, atol=1e-8)
    assert np.count_nonzero(np.abs(jac[0]) > 1e-12) == N                 # diagonal only


@pytest.mark.parametrize("angle, force, speed", [
    (np.pi / 2, (1.0, 0.0), (1.0, 0.0)),        # broadside: f / eta_perp (eta_perp = 1)
    (np.pi / 2, (0.0, -1.0), (0.0, -2.0)),      # edgewise: f / eta_par (gamma = 0.5)
    (np.pi / 4, (0.0, -1.0), (-0.5, -1.5)),     # oblique: the RFT mobility, t (t.f) / gamma + n (n.f)
])
def test_free_straight_filament_sediments_at_the_rft_speed(angle, force, speed):
    """A free straight filament under a uniform force per length translates rigidly at the RFT
    velocity: t (t . f) / gamma + n (n . f) (units eta_perp = 1, L = 1), its shape unchanged."""
    n, t_final, gamma = 12, 0.1, 0.5
    th = np.full((2, n), angle)
    r = simulate(th, np.zeros((2, 2)), RunParams(0.0, gamma=gamma, t_final=t_final),
                 numerics=Numerics(steps=100, growth_m=4, first_step=1e-3),
                 physics=Physics(ends="free", body_force=force), save=SaveAt(times=3), device="cpu")
    assert np.all(r.status == 0)
    np.testing.assert_allclose(r.q[:, -1, :2], np.broadcast_to(np.array(speed) * t_final, (2, 2)), atol=1e-10)
    np.testing.assert_allclose(np.cumsum(r.q[:, -1, 2:], axis=1), th, atol=1e-12)
    assert np.abs(r.forces[:, -1]).max() < 1e-12                          # free ends carry no force


def test_driven_filament_under_gravity_chain_matches_dense():
    """Buckling under the drive with a transverse body force: the chain solver (which leaves the
    force's Jacobian out of its matrix) and the dense LU (which has it) reach the same states, the
    end forces balance the drag and the body force, and the force bends the filament its way."""
    n, bu = 10, 20.0
    th = np.cumsum(np.random.default_rng(5).normal(0.0, 1e-4, (2, n)), axis=1)
    kw = dict(numerics=None, physics=Physics(body_force=(0.0, -40.0)), save=SaveAt(times=5), device="cpu")
    runs = []
    for solver in ("chain", "dense"):
        kw["numerics"] = Numerics(steps=400, growth_m=16, solver=solver, newton_test="update")
        runs.append(simulate(th, np.zeros((2, 2)), RunParams(bu, t_final=0.3 / bu), **kw))
    chain, dense = runs
    assert np.all(chain.status == 0) and np.all(dense.status == 0)
    assert np.abs(nodes(chain.q) - nodes(dense.q)).max() < 1e-9
    assert np.abs(chain.forces - dense.forces).max() < 1e-7 * np.abs(dense.forces).max()
    assert nodes(chain.q)[:, -1, :, 1].mean() < -1e-3                    # sags along the force
    plain = simulate(th, np.zeros((2, 2)), RunParams(bu, t_final=0.3 / bu), numerics=Numerics(steps=400, growth_m=16),
                     save=SaveAt(times=5), device="cpu")
    assert np.abs(nodes(plain.q) - nodes(chain.q)).max() > 1e-3           # the force does something


def test_scene_key_registry_entry_and_switch():
    """[body_force] is a scene table from the registry; it compiles the "body" switch in and only then."""
    sc = scene_from_dict({"drive": {"bu": 10.0}, "body_force": {"fy": -2.0}})
    assert sc.body_force == (0.0, -2.0)
    assert effects.kernel_switches(sc)["body"] and not effects.kernel_switches(Scene(bu=10.0))["body"]
    assert "body force" in effects.enabled(sc)
    with pytest.raises(ValueError, match="body_force"):
        scene_from_dict({"drive": {"bu": 10.0}, "body_force": {"fy": float("nan")}})
    with pytest.raises(ValueError, match="body_force"):
        scene_from_dict({"drive": {"bu": 10.0}, "filament": {"dimension": 3}, "body_force": {"fy": 1.0}})
