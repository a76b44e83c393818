"""f1, f2, f3 and the extra metrics on trajectories whose answers are known by construction."""

import numpy as np
import pytest

from posture_gym.model import UPRIGHT_STATE, FourLinkModel
from posture_gym.objectives import FALL_F1_DEG, evaluate
from posture_gym.trajectory import Trajectory

MODEL = FourLinkModel()


def trajectory(angle_error_deg, torques):
    """States at upright plus the given angle errors (P, T+1, 4) in degrees; zero velocity."""
    err = np.deg2rad(np.asarray(angle_error_deg, dtype=float))
    x = np.zeros((*err.shape[:-1], 8))
    x[...] = UPRIGHT_STATE
    x[..., :4] += err
    return Trajectory(x, np.asarray(torques, dtype=float), 0.01)


def test_f1_is_the_final_angle_rmse_in_degrees():
    err = np.zeros((1, 11, 4))
    err[0, -1] = [1.0, -2.0, 2.0, 0.0]
    obj = evaluate(trajectory(err, np.zeros((1, 10, 4))), MODEL)
    assert obj.f1[0] == pytest.approx(np.sqrt((1 + 4 + 4 + 0) / 4))


def test_f2_is_the_mean_over_steps_of_summed_absolute_torque():
    u = np.zeros((1, 4, 4))
    u[0, 0] = [10, -10, 0, 0]
    u[0, 3] = [0, 0, -5, 5]
    obj = evaluate(trajectory(np.zeros((1, 5, 4)), u), MODEL)
    assert obj.f2[0] == pytest.approx((20 + 10) / 4)
    assert obj.peak_torque[0] == 10.0


def test_f3_is_the_first_time_after_which_the_error_stays_inside_the_tolerance():
    err = np.zeros((3, 101, 4))  # errors small enough to keep the centre of mass over the foot
    err[0, :30, 3] = 8.0  # outside until step 30
    err[1, :30, 3] = 8.0
    err[1, 60, 3] = -6.0  # leaves again at step 60: recovered only at 61
    err[2, :, 0] = -7.0  # never inside 5 degrees
    obj = evaluate(trajectory(err, np.zeros((3, 100, 4))), MODEL)
    np.testing.assert_allclose(obj.f3, [0.30, 0.61, 1.00])
    assert evaluate(trajectory(err, np.zeros((3, 100, 4))), MODEL, tolerance_deg=10.0).f3[2] == 0.0


def test_a_fall_gets_finite_worse_values_and_a_flag():
    err = np.zeros((2, 101, 4))
    err[0, 40:, 0] = 60.0  # the ankle goes 15 degrees past its 45 degree range at step 40
    obj = evaluate(trajectory(err, np.ones((2, 100, 4))), MODEL)
    assert obj.fell.tolist() == [True, False]
    assert obj.fall_time[0] == pytest.approx(0.40) and np.isnan(obj.fall_time[1])
    assert obj.f1[0] == FALL_F1_DEG and obj.f2[0] == 2000.0 and obj.f3[0] == pytest.approx(1.0 + 0.6)
    assert np.all(obj.F[0] > obj.F[1])  # dominated by the standing one
    assert obj.range_excursion_deg.tolist() == pytest.approx([15.0, 0.0])


def test_a_small_overshoot_past_a_joint_range_is_reported_not_a_fall():
    err = np.zeros((1, 11, 4))
    err[0, 3, 1] = -7.0  # the knee 2 degrees past its -5 degree stop
    obj = evaluate(trajectory(err, np.zeros((1, 10, 4))), MODEL)
    assert not obj.fell[0] and obj.range_excursion_deg[0] == pytest.approx(2.0)


def test_nan_states_are_diverged_never_nan_objectives():
    tr = trajectory(np.zeros((2, 11, 4)), np.zeros((2, 10, 4)))
    tr.x[0, 5:] = np.nan
    obj = evaluate(tr, MODEL)
    assert obj.diverged.tolist() == [True, False] and obj.fell[0]
    assert np.all(np.isfinite(obj.F)) and np.isfinite(obj.zmp_excursion).all()


def test_zmp_excursion_measures_distance_outside_the_foot():
    # standing still with an ankle torque tau: ZMP = tau / (m g); 250 N*m puts it 0.364 m forward
    u = np.zeros((1, 3, 4))
    u[0, 1, 0] = 250.0
    obj = evaluate(trajectory(np.zeros((1, 4, 4)), u), MODEL)
    expected = 250.0 / (MODEL.total_mass * MODEL.gravity) - MODEL.foot_toe
    assert obj.zmp_excursion[0] == pytest.approx(expected)
    assert evaluate(trajectory(np.zeros((1, 4, 4)), np.zeros((1, 3, 4))), MODEL).zmp_excursion[0] == 0.0


def test_row_gives_plain_numbers():
    obj = evaluate(trajectory(np.zeros((2, 3, 4)), np.zeros((2, 2, 4))), MODEL)
    row = obj.row(1)
    assert set(row) >= {"f1", "f2", "f3", "fell", "peak_torque", "zmp_excursion"}
    assert isinstance(row["f1"], float) and isinstance(row["fell"], bool)


def test_bad_input():
    with pytest.raises(ValueError, match="tolerance_deg must be positive"):
        evaluate(trajectory(np.zeros((1, 3, 4)), np.zeros((1, 2, 4))), MODEL, tolerance_deg=0.0)
    with pytest.raises(ValueError, match="expected states"):
        evaluate(Trajectory(np.zeros((1, 3, 8)), np.zeros((1, 3, 4)), 0.01), MODEL)


def test_one_unbatched_trajectory_is_one_robot():
    tr = trajectory(np.zeros((1, 6, 4)), np.ones((1, 5, 4)))
    single = evaluate(Trajectory(tr.x[0], tr.u[0], tr.dt), MODEL)
    np.testing.assert_array_equal(single.F, evaluate(tr, MODEL).F)
