"""Q-bit arrays: observation statistics, the rotation lookup, H-epsilon, decoding."""

import numpy as np
import pytest

from optimizers.qbits import decode, gray_to_binary, h_epsilon, init_qbits, observe, rotate, rotation_angles


def test_initial_qbits_observe_ones_half_the_time():
    q = init_qbits((3, 2, 400))
    assert q.shape == (3, 2, 400, 2)
    np.testing.assert_allclose((q**2).sum(-1), 1.0)
    bits = observe(q, 5, np.random.default_rng(0))
    assert bits.shape == (3, 2, 5, 400) and bits.dtype == bool
    assert abs(bits.mean() - 0.5) < 0.02


def test_observation_frequency_follows_beta_squared():
    beta = np.sqrt(np.array([0.0, 0.1, 0.9, 1.0]))
    q = np.stack([np.sqrt(1 - beta**2), beta], -1)[None]  # (1, 4, 2)
    freq = observe(q, 20000, np.random.default_rng(1)).mean(axis=(0, 1))
    np.testing.assert_allclose(freq, beta**2, atol=0.01)


def test_rotation_lookup_table():
    x = np.array([0, 0, 1, 1], bool)
    b = np.array([0, 1, 0, 1], bool)
    np.testing.assert_allclose(rotation_angles(x, b, 0.1), [0.0, 0.1, -0.1, 0.0])


@pytest.mark.parametrize("quadrant", [(1, 1), (1, -1), (-1, 1), (-1, -1)])
def test_positive_angle_raises_probability_of_one_in_every_quadrant(quadrant):
    q = np.array([[quadrant[0] * 0.8, quadrant[1] * 0.6]])
    up = rotate(q, np.array([0.05]))
    down = rotate(q, np.array([-0.05]))
    assert up[0, 1] ** 2 > 0.36 > down[0, 1] ** 2
    np.testing.assert_allclose((up**2).sum(-1), 1.0)


def test_rotation_at_an_axis_uses_sign_plus_one():
    q = np.array([[1.0, 0.0]])  # alpha * beta = 0
    np.testing.assert_allclose(rotate(q, np.array([0.1])), [[np.cos(0.1), np.sin(0.1)]])


def test_repeated_rotation_drives_qbits_to_the_reference():
    q = init_qbits((1, 8))
    ref = np.array([[1, 0, 1, 1, 0, 0, 1, 0]], bool)
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = observe(q, 1, rng)[:, 0]
        q = rotate(q, rotation_angles(x, ref, 0.01 * np.pi))
    np.testing.assert_array_equal(q[0, :, 1] ** 2 > 0.9, ref[0])


def test_h_epsilon_keeps_probabilities_away_from_0_and_1():
    eps = 0.01
    q = np.array([[1.0, 0.0], [0.0, 1.0], [0.8, 0.6], [np.sqrt(0.995), -np.sqrt(0.005)]])
    out = h_epsilon(q, eps)
    np.testing.assert_allclose(out[0] ** 2, [1 - eps, eps])
    np.testing.assert_allclose(out[1] ** 2, [eps, 1 - eps])
    np.testing.assert_array_equal(out[2], q[2])
    np.testing.assert_allclose(out[3] ** 2, [1 - eps, eps])
    with pytest.raises(ValueError, match="epsilon"):
        h_epsilon(q, 0.7)


def test_decode_binary_msb_first_within_bounds():
    bits = np.array([[0, 0, 0, 1, 1, 1, 1, 0, 1]], bool)  # three 3-bit variables: 0, 7, 5
    np.testing.assert_allclose(decode(bits, [0, -1, 10], [7, 1, 24], 3), [[0.0, 1.0, 20.0]])
    with pytest.raises(ValueError, match="expected 3 x 3"):
        decode(bits[:, :8], [0, 0, 0], [1, 1, 1], 3)


def test_gray_decoding():
    gray = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], bool)
    np.testing.assert_array_equal(gray_to_binary(gray), [[0, 0], [0, 1], [1, 0], [1, 1]])
    np.testing.assert_allclose(decode(gray, [0], [3], 2, gray=True)[:, 0], [0, 1, 2, 3])
