import numpy as np
import jax.numpy as jnp
import pytest

from mjxplan.spaces import Space, slerp


def test_se2_distance_wraps_yaw_like_ompl():
    s = Space("SE2", (0, 0), (10, 10))
    a = np.array([[1.0, 1.0, np.pi - 0.1]])
    b = np.array([[1.0, 1.0, -np.pi + 0.1]])
    # OMPL: |dxy| + 0.5 * shortest angle
    assert s.distance(a, b)[0] == pytest.approx(0.5 * 0.2)
    mid = s.interpolate(a, b, 0.5)
    assert abs(abs(mid[0, 2]) - np.pi) < 1e-9


def test_se3_distance_and_slerp():
    s = Space("SE3", (-1, -1, -1), (1, 1, 1))
    ident = np.array([0, 0, 0, 0, 0, 0, 1.0])
    half_turn_z = np.array([0, 0, 0, 0, 0, 1.0, 0])
    # arc = acos(|<q1,q2>|) = pi/2 for a rotation of pi
    assert s.distance(ident, half_turn_z) == pytest.approx(np.pi / 2)
    mid = s.interpolate(ident, half_turn_z, 0.5)
    assert np.allclose(mid[3:], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    q = s.sample(np.random.default_rng(0), 100)
    assert np.allclose(np.linalg.norm(q[:, 3:], axis=1), 1)
    assert s.in_bounds(q).all()


def test_slerp_shorter_arc_and_jax_numpy_agree():
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = -np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    t = np.array(0.5)
    out = slerp(q0, q1, t)
    assert np.allclose(np.abs(out), [0, 0, np.sin(0.15), np.cos(0.15)], atol=1e-9)
    assert np.allclose(np.asarray(slerp(jnp.asarray(q0), jnp.asarray(q1), 0.5)), out, atol=1e-6)


def test_rn_sampling_bounds_and_errors():
    s = Space("Rn", (-2, 0), (2, 1))
    q = s.sample(np.random.default_rng(1), 1000)
    assert q.shape == (1000, 2) and s.in_bounds(q).all()
    assert not s.in_bounds(np.array([3.0, 0.5]))
    assert not s.in_bounds(np.array([np.nan, 0.5]))
    with pytest.raises(ValueError, match="min 3.0 > max 1.0"):
        Space("Rn", (3.0,), (1.0,))
    with pytest.raises(ValueError, match="unknown planning space"):
        Space("SO7", (0,), (1,))
