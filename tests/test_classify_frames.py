"""The body-frame settle measure and the contact-aware class on constructed shapes: rigid motion is
settled, deformation is not; a loop closed by contact is a loop."""
import numpy as np

from warp_filament.classify import CLASS_CODES, classify, settle_ratio


def arch_state(n=30, turn=2.0 * np.pi, x1=(0.0, 0.0), theta1=0.3):
    """q (N+2,) of an arch of one-signed, uniform curvature turning by ``turn`` in total (2 pi: a
    closed ring whose ends nearly meet, no crossing)."""
    alpha = np.full(n - 1, turn / (n - 1))
    return np.concatenate([x1, [theta1], alpha])


def rigidly_moved(q, angle, shift):
    """The same shape turned by ``angle`` about its proximal end and translated by ``shift``."""
    out = q.copy()
    out[2] += angle
    out[:2] += shift
    return out


def records(q_prev, q_last):
    """(tau (2,), q (1, 2, N+2)): the two states as the last two records of one run."""
    return np.array([0.98, 1.0]), np.stack([q_prev, q_last])[None]


def test_rigid_rotation_is_settled_in_the_body_frame_only():
    q1 = arch_state()
    q0 = rigidly_moved(q1, -0.2, np.array([-0.01, 0.0]))     # the previous record, turned and shifted
    q0[3] += 1e-3                                           # and a slight deformation, as the drive makes
    tau, q = records(q0, q1)
    old = settle_ratio(q, body=False)[0]
    new = settle_ratio(q, body=True)[0]
    assert old > 3.0, old                  # the x_1-relative measure sees the rotation
    assert new < 1.0, new                  # the body frame does not
    cls_old, _ = classify(tau, q, settle_body=False)
    cls_new, feat = classify(tau, q)
    assert cls_old[0] == CLASS_CODES["unsettled"]
    assert cls_new[0] == CLASS_CODES["flip"]
    assert np.isclose(feat["settle_ratio_x1"][0], old)


def test_an_arch_snapping_through_is_unsettled_in_both_frames():
    """An arch over the ends that snaps through to its mirror image (the ends barely move)."""
    q0 = arch_state(turn=-np.pi, theta1=np.pi / 2)                # bulging up
    q1 = arch_state(turn=0.99 * np.pi, theta1=-0.99 * np.pi / 2)  # bulging down, chord 1 % longer
    tau, q = records(q0, q1)
    assert settle_ratio(q, body=False)[0] > 3.0
    assert settle_ratio(q, body=True)[0] > 3.0
    assert classify(tau, q)[0][0] == CLASS_CODES["unsettled"]


def test_body_frame_ratio_never_exceeds_the_x1_ratio():
    rng = np.random.default_rng(3)
    q = rng.normal(0.0, 0.3, (50, 2, 12))
    assert np.all(settle_ratio(q, body=True) <= settle_ratio(q, body=False) + 1e-15)


def ring_closed_by_contact(n=30, tail=8):
    """q (N+2,) of a tail along +x, a regular polygon turning by 2 pi (back onto the tail's end
    node, touching it) and a tail going on along +x: a loop closed by contact, without a crossing."""
    ring = n - 2 * tail                                 # segments of the polygon
    alpha = np.zeros(n - 1)                             # joints 2..N: ring joints turn 2 pi / ring each
    alpha[tail - 1:tail - 1 + ring] = 2.0 * np.pi / ring
    return np.concatenate([[0.0, 0.0, 0.0], alpha])


def test_contact_aware_class_sees_a_loop_closed_by_contact():
    from warp_filament.classify import touching_pairs
    from warp_filament.diagnostics import nodes

    q = ring_closed_by_contact()
    rec = np.stack([q, q])[None]
    tau = np.array([0.98, 1.0])
    x = nodes(q)
    assert touching_pairs(x, 0.5 / 30) > 0
    plain, feat = classify(tau, rec)
    assert feat["crossings"][0] == 0 and plain[0] == CLASS_CODES["flip"]       # crossings cannot see it
    aware, feat = classify(tau, rec, contact_range=0.5 / 30)
    assert aware[0] == CLASS_CODES["loop"] and feat["touching"][0] > 0
    # an open arch touches nothing and stays a flip
    arch = np.stack([arch_state(turn=np.pi)] * 2)[None]
    assert classify(tau, arch, contact_range=0.5 / 30)[0][0] == CLASS_CODES["flip"]
