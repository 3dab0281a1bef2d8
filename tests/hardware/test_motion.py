"""Ruckig motions: joint limits at every sample, time-optimality, straight TCP lines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

from hardware.config import CellConfig, MotionLimits
from hardware.errors import JointLimitError, UnreachablePoseError
from hardware.kinematics import HOME_JOINTS, SOFT_LOWER, SOFT_UPPER, RobotModel
from hardware.motion import MotionPlanner, check_limits
from hardware.transforms import make_transform, rotation_angle, top_down_rotation
from hardware.types import JointTrajectory

LIMITS = MotionLimits()


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(scope="module")
def planner(model: RobotModel) -> MotionPlanner:
    return MotionPlanner(model, LIMITS)


def min_rest_to_rest_time(distance: float, v: float, a: float, j: float) -> float:
    """Shortest rest-to-rest time over ``distance`` under velocity, acceleration and jerk limits."""
    d = abs(distance)

    def ramp(v_peak: float) -> tuple[float, float]:
        # Time and distance to reach v_peak from rest (and, mirrored, to stop from it).
        t = v_peak / a + a / j if v_peak >= a * a / j else 2.0 * math.sqrt(v_peak / j)
        return t, v_peak * t / 2.0

    t_ramp, d_ramp = ramp(v)
    if 2.0 * d_ramp <= d:
        return 2.0 * t_ramp + (d - 2.0 * d_ramp) / v
    # The peak velocity is never reached: solve 2 * d_ramp(v_peak) = d.
    v_peak = a / 2.0 * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * d / a))
    if v_peak < a * a / j:
        v_peak = (d * math.sqrt(j) / 2.0) ** (2.0 / 3.0)
    return 2.0 * ramp(v_peak)[0]


def ruckig_duration(start: np.ndarray, goal: np.ndarray) -> float:
    """Ruckig's own duration for the same move, asked for directly."""
    inp = InputParameter(7)
    inp.current_position, inp.target_position = start.tolist(), goal.tolist()
    inp.max_velocity = list(LIMITS.max_velocity)
    inp.max_acceleration = list(LIMITS.max_acceleration)
    inp.max_jerk = list(LIMITS.max_jerk)
    trajectory = Trajectory(7)
    Ruckig(7).calculate(inp, trajectory)
    return float(trajectory.duration)


def line_deviation(model: RobotModel, traj: JointTrajectory, p0: np.ndarray, p1: np.ndarray) -> float:
    """Largest distance of the sampled TCP positions from the segment p0-p1."""
    axis = (p1 - p0) / np.linalg.norm(p1 - p0)
    worst = 0.0
    for q in traj.positions:
        offset = model.fk_tcp(q)[:3, 3] - p0
        along = float(np.clip(offset @ axis, 0.0, np.linalg.norm(p1 - p0)))
        worst = max(worst, float(np.linalg.norm(offset - along * axis)))
    return worst


def test_random_joint_moves_respect_every_limit(planner: MotionPlanner) -> None:
    rng = np.random.default_rng(3)
    for _ in range(6):
        start, goal = rng.uniform(SOFT_LOWER, SOFT_UPPER, size=(2, 7)) * 0.8
        traj = planner.move_joints(start, goal)
        assert check_limits(traj, LIMITS) == []
        np.testing.assert_allclose(traj.start, start, atol=1e-12)
        np.testing.assert_allclose(traj.end, goal, atol=1e-9)
        np.testing.assert_allclose(traj.velocities[[0, -1]], 0.0, atol=1e-9)
        assert traj.times[0] == 0.0
        np.testing.assert_allclose(np.diff(traj.times)[:-1], LIMITS.sample_period, rtol=1e-9)
        assert traj.duration == pytest.approx(ruckig_duration(start, goal), rel=1e-9)


@pytest.mark.parametrize("joint", [0, 3, 6])
@pytest.mark.parametrize("distance", [0.02, 0.3, 2.0])
def test_single_joint_moves_are_time_optimal(planner: MotionPlanner, joint: int, distance: float) -> None:
    start = HOME_JOINTS.copy()
    goal = start.copy()
    goal[joint] += distance if start[joint] + distance < SOFT_UPPER[joint] else -distance
    traj = planner.move_joints(start, goal)
    bound = min_rest_to_rest_time(
        distance, LIMITS.max_velocity[joint], LIMITS.max_acceleration[joint], LIMITS.max_jerk[joint]
    )
    assert bound >= distance / LIMITS.max_velocity[joint]
    assert traj.duration >= bound * (1.0 - 1e-6)
    assert traj.duration <= bound * 1.01
    assert traj.duration == pytest.approx(ruckig_duration(start, goal), rel=0.02)


def test_synchronised_move_is_no_faster_than_its_slowest_joint(planner: MotionPlanner) -> None:
    start, goal = HOME_JOINTS, HOME_JOINTS + np.array([0.8, 0.3, -0.5, 0.2, 1.5, -0.6, 2.0])
    traj = planner.move_joints(start, goal)
    bounds = [
        min_rest_to_rest_time(d, v, a, j)
        for d, v, a, j in zip(
            goal - start, LIMITS.max_velocity, LIMITS.max_acceleration, LIMITS.max_jerk, strict=True
        )
    ]
    assert traj.duration >= max(bounds) * (1.0 - 1e-6)


def test_velocity_scale_slows_moves_down(model: RobotModel) -> None:
    slow_limits = MotionLimits(velocity_scale=0.25)
    goal = HOME_JOINTS + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    slow = MotionPlanner(model, slow_limits).move_joints(HOME_JOINTS, goal)
    fast = MotionPlanner(model, LIMITS).move_joints(HOME_JOINTS, goal)
    assert slow.duration > 2.0 * fast.duration
    assert check_limits(slow, slow_limits) == []
    assert check_limits(fast, slow_limits) != []


def test_move_joints_refuses_goals_outside_the_soft_limits(planner: MotionPlanner) -> None:
    goal = HOME_JOINTS.copy()
    goal[5] = math.radians(270.0)
    with pytest.raises(JointLimitError, match="joint6"):
        planner.move_joints(HOME_JOINTS, goal)


def test_check_limits_reports_violations() -> None:
    times = np.asarray(np.arange(5) * LIMITS.sample_period, dtype=np.float64)
    positions = np.zeros((5, 7))
    positions[2:, 1] = 0.1  # a 0.1 rad step in one sample: far over every limit of joint2
    problems = check_limits(JointTrajectory(times, positions, np.zeros((5, 7))), LIMITS)
    assert any("joint2 velocity" in p for p in problems)
    assert any("joint2 jerk" in p for p in problems)
    assert not any("joint1" in p for p in problems)


def grasp_moves(model: RobotModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start joints, goal TCP pose) of the cell's straight-line moves around one grasp and one push."""
    cfg = CellConfig()
    grasp = np.array([0.62, 0.12, 0.02])
    R = top_down_rotation(math.radians(-67.5))
    above = grasp + np.array([0.0, 0.0, cfg.approach_height])
    q_above = model.ik(make_transform(R, above), HOME_JOINTS)
    q_grasp = model.ik(make_transform(R, grasp), q_above)
    push_start = np.array([0.45, -0.15, 0.015])
    yaw = math.radians(45.0)
    q_push = model.ik(make_transform(top_down_rotation(yaw), push_start), HOME_JOINTS)
    push_end = push_start + cfg.push_length * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    return [
        (HOME_JOINTS, make_transform(R, above)),  # approach
        (q_above, make_transform(R, grasp)),  # descend
        (q_grasp, make_transform(R, grasp + np.array([0.0, 0.0, cfg.lift_height]))),  # lift
        (q_push, make_transform(top_down_rotation(yaw), push_end)),  # push
    ]


def test_linear_moves_follow_the_line_within_the_joint_limits(
    model: RobotModel, planner: MotionPlanner
) -> None:
    for q_start, T_goal in grasp_moves(model):
        traj = planner.move_linear(q_start, T_goal)
        assert check_limits(traj, LIMITS) == []
        np.testing.assert_allclose(traj.start, q_start, atol=1e-12)
        reached = model.fk_tcp(traj.end)
        assert np.linalg.norm(reached[:3, 3] - T_goal[:3, 3]) < 1e-6
        assert rotation_angle(reached, T_goal) < 1e-6
        assert line_deviation(model, traj, model.fk_tcp(q_start)[:3, 3], T_goal[:3, 3]) < 1e-3
        assert np.all(traj.positions >= SOFT_LOWER) and np.all(traj.positions <= SOFT_UPPER)
        # The Cartesian speed cap holds too.
        tcp = np.array([model.fk_tcp(q)[:3, 3] for q in traj.positions])
        speeds = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / np.diff(traj.times)
        assert speeds.max() <= LIMITS.cartesian_speed * 1.001


def test_linear_moves_slow_down_to_respect_tight_joint_limits(model: RobotModel) -> None:
    tight = MotionLimits(max_acceleration=(1.0,) * 7, max_jerk=(5.0,) * 7)
    q_start, T_goal = grasp_moves(model)[1]
    traj = MotionPlanner(model, tight).move_linear(q_start, T_goal)
    assert check_limits(traj, tight) == []
    assert traj.duration > MotionPlanner(model, LIMITS).move_linear(q_start, T_goal).duration
    assert np.linalg.norm(model.fk_tcp(traj.end)[:3, 3] - T_goal[:3, 3]) < 1e-6


def test_linear_move_errors(model: RobotModel, planner: MotionPlanner) -> None:
    q_start = HOME_JOINTS
    T_far = make_transform(top_down_rotation(0.0), [1.4, -0.113, 0.127])
    with pytest.raises(UnreachablePoseError, match="% of the way"):
        planner.move_linear(q_start, T_far)
    with pytest.raises(ValueError, match="speed cap"):
        planner.move_linear(q_start, model.fk_tcp(q_start), speed=2.0)
    still = planner.move_linear(q_start, model.fk_tcp(q_start))
    assert still.duration == 0.0


def test_move_through_chains_linear_moves(model: RobotModel, planner: MotionPlanner) -> None:
    moves = grasp_moves(model)
    traj = planner.move_through(moves[1][0], [moves[1][1], moves[2][1]])
    np.testing.assert_allclose(model.fk_tcp(traj.end)[:3, 3], moves[2][1][:3, 3], atol=1e-6)
    assert check_limits(traj, LIMITS) == []
