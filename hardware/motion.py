"""Time-optimal, jerk-limited motions of the Rizon 4 with ruckig.

Joint moves are one synchronised ruckig trajectory of all seven joints. Straight-line moves time a path
parameter s in [0, 1] with a one-degree-of-freedom ruckig profile under Cartesian limits, solve IK at
every sample seeded by the previous one, and slow the profile down until every joint velocity,
acceleration and jerk (by finite differences of the samples) is within the joint limits.

The Cartesian limits of straight-line moves are the configured TCP speed cap and these defaults (the
arm's published data gives none): 2.0 m/s^2 and 20 m/s^3 for the TCP, 1.5 rad/s, 6 rad/s^2 and
60 rad/s^3 for its rotation. ``MotionLimits.velocity_scale`` scales joint and Cartesian speeds alike.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, Result, Ruckig, Trajectory

from hardware.config import MotionLimits
from hardware.errors import UnreachablePoseError
from hardware.kinematics import RobotModel
from hardware.transforms import Matrix4, rigidity_error, rotation_angle
from hardware.types import JointTrajectory

CARTESIAN_ACCELERATION = 2.0  # m/s^2
CARTESIAN_JERK = 20.0  # m/s^3
ANGULAR_SPEED = 1.5  # rad/s
ANGULAR_ACCELERATION = 6.0  # rad/s^2
ANGULAR_JERK = 60.0  # rad/s^3
# Samples of a line are solved this tightly: IK noise would otherwise dominate finite-difference jerks.
_LINE_POS_TOL = 1e-9
_LINE_ROT_TOL = 1e-8
_LIMIT_TOL = 0.01  # relative slack of the finite-difference limit checks
_MAX_RETIMES = 8


def finite_differences(traj: JointTrajectory) -> tuple[NDArray[np.float64], ...]:
    """Velocity, acceleration and jerk estimates of a sampled trajectory.

    Divided differences of orders 1-3 (times 1!, 2!, 3!). Each equals a weighted average of the true
    derivative over its window, so a trajectory within a limit gives estimates within it too, even with
    the shorter final interval.
    """
    t, q = traj.times, traj.positions
    d1 = np.diff(q, axis=0) / np.diff(t)[:, None]
    d2 = np.diff(d1, axis=0) / (t[2:] - t[:-2])[:, None]
    d3 = np.diff(d2, axis=0) / (t[3:] - t[:-3])[:, None]
    return d1, 2.0 * d2, 6.0 * d3


def check_limits(traj: JointTrajectory, limits: MotionLimits, *, rel_tol: float = _LIMIT_TOL) -> list[str]:
    """Joint velocity, acceleration and jerk violations of a sampled trajectory (empty if none).

    Args:
        traj: the trajectory to check.
        limits: the joint limits (velocity scaled by ``velocity_scale``).
        rel_tol: allowed relative excess, for rounding in the samples.

    Returns:
        One line per violated (quantity, joint): the worst value, the limit and when it happens.
    """
    bounds = (
        ("velocity", np.asarray(limits.max_velocity) * limits.velocity_scale, "rad/s"),
        ("acceleration", np.asarray(limits.max_acceleration), "rad/s^2"),
        ("jerk", np.asarray(limits.max_jerk), "rad/s^3"),
    )
    problems: list[str] = []
    for (name, bound, unit), values in zip(bounds, finite_differences(traj), strict=True):
        if values.size == 0:
            continue
        worst = np.abs(values).max(axis=0)
        for joint in np.flatnonzero(worst > bound * (1.0 + rel_tol) + 1e-9):
            at = float(traj.times[int(np.abs(values[:, joint]).argmax())])
            problems.append(
                f"joint{joint + 1} {name} {worst[joint]:.3f} {unit} exceeds {bound[joint]:.3f} "
                f"near t={at:.3f} s"
            )
    return problems


def _sample_times(duration: float, period: float) -> NDArray[np.float64]:
    """0, period, 2 period, ... and exactly ``duration`` (a last gap under 1 us is merged into it)."""
    times = np.arange(0.0, duration, period)
    if times.size > 1 and duration - times[-1] < 1e-6:
        times = times[:-1]
    return np.append(times, duration) if duration > 0.0 else np.zeros(1)


def _rest_to_rest(
    start: ArrayLike, goal: ArrayLike, *, velocity: ArrayLike, acceleration: ArrayLike, jerk: ArrayLike
) -> Trajectory:
    """Ruckig's time-optimal synchronised trajectory from rest to rest."""
    return _time_optimal(start, goal, velocity=velocity, acceleration=acceleration, jerk=jerk)


def _time_optimal(
    start: ArrayLike,
    goal: ArrayLike,
    *,
    velocity: ArrayLike,
    acceleration: ArrayLike,
    jerk: ArrayLike,
    start_velocity: ArrayLike | None = None,
    goal_velocity: ArrayLike | None = None,
    start_acceleration: ArrayLike | None = None,
    goal_acceleration: ArrayLike | None = None,
) -> Trajectory:
    """Ruckig's time-optimal synchronised trajectory between two states (at rest where not given)."""
    start_v, goal_v = np.asarray(start, float), np.asarray(goal, float)
    dofs = start_v.size
    inp = InputParameter(dofs)
    inp.current_position = start_v.tolist()
    inp.current_velocity = _or_zeros(start_velocity, dofs)
    inp.current_acceleration = _or_zeros(start_acceleration, dofs)
    inp.target_position = goal_v.tolist()
    inp.target_velocity = _or_zeros(goal_velocity, dofs)
    inp.target_acceleration = _or_zeros(goal_acceleration, dofs)
    inp.max_velocity = np.asarray(velocity, float).tolist()
    inp.max_acceleration = np.asarray(acceleration, float).tolist()
    inp.max_jerk = np.asarray(jerk, float).tolist()
    trajectory = Trajectory(dofs)
    result = Ruckig(dofs).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig could not plan the move ({result}); check the limits are positive")
    return trajectory


def _or_zeros(values: ArrayLike | None, dofs: int) -> list[float]:
    return [0.0] * dofs if values is None else np.asarray(values, float).reshape(dofs).tolist()


class MotionPlanner:
    """Plans joint and straight-line TCP motions that respect the arm's joint limits.

    Args:
        model: the kinematic model (IK, FK, soft limits).
        limits: joint velocity/acceleration/jerk limits, TCP speed cap and sample period.
    """

    def __init__(self, model: RobotModel, limits: MotionLimits) -> None:
        if model.dof != len(limits.max_velocity):
            raise ValueError(
                f"the model has {model.dof} joints but the limits describe {len(limits.max_velocity)}"
            )
        self.model = model
        self.limits = limits

    def move_joints(
        self,
        q_start: ArrayLike,
        q_goal: ArrayLike,
        *,
        start_velocity: ArrayLike | None = None,
        goal_velocity: ArrayLike | None = None,
        start_acceleration: ArrayLike | None = None,
        goal_acceleration: ArrayLike | None = None,
    ) -> JointTrajectory:
        """Time-optimal joint move, all joints synchronised to finish together.

        Args:
            q_start: joint angles at the start, rad.
            q_goal: joint angles at the end, rad.
            start_velocity: joint velocities at the start (default: at rest), rad/s; a move that goes on
                from where another one ends still moving.
            goal_velocity: joint velocities at the end (default: at rest), rad/s; a via point passed
                moving, to blend into the next motion.
            start_acceleration, goal_acceleration: joint accelerations there (default: zero), rad/s^2,
                so that a blend with a straight line, whose joints accelerate along its curve in joint
                space, has no jump in acceleration.

        Raises:
            JointLimitError: if ``q_goal`` is outside the soft limits.
            ValueError: if a vector is not 7 finite joint values or a velocity exceeds the limits.
        """
        start, goal = self.model.joint_vector(q_start), self.model.joint_vector(q_goal)
        self.model.check_joint_limits(goal)
        lim = self.limits
        v_max = np.asarray(lim.max_velocity) * lim.velocity_scale
        for name, given in (("start_velocity", start_velocity), ("goal_velocity", goal_velocity)):
            if given is None:
                continue
            v = np.asarray(given, dtype=np.float64)
            if v.shape != (7,) or not (np.isfinite(v).all() and (np.abs(v) <= v_max * (1 + 1e-9)).all()):
                raise ValueError(
                    f"{name} must be 7 finite values within the velocity limits, "
                    f"got {np.round(v, 3).tolist()}"
                )
        ruckig_traj = _time_optimal(
            start,
            goal,
            velocity=v_max,
            acceleration=lim.max_acceleration,
            jerk=lim.max_jerk,
            start_velocity=start_velocity,
            goal_velocity=goal_velocity,
            start_acceleration=start_acceleration,
            goal_acceleration=goal_acceleration,
        )
        times = _sample_times(ruckig_traj.duration, lim.sample_period)
        samples = [ruckig_traj.at_time(float(t)) for t in times]
        return JointTrajectory(
            times=times,
            positions=np.array([s[0] for s in samples]),
            velocities=np.array([s[1] for s in samples]),
            accelerations=np.array([s[2] for s in samples]),
        )

    def move_linear(
        self,
        q_start: ArrayLike,
        T_goal_tcp: ArrayLike,
        *,
        speed: float | None = None,
        start_speed: float = 0.0,
        end_speed: float = 0.0,
    ) -> JointTrajectory:
        """Straight-line TCP motion (linear position, slerped orientation), from rest to rest by default.

        Args:
            q_start: joint angles at the start, rad.
            T_goal_tcp: target TCP pose in the base frame.
            speed: TCP speed cap, m/s (default and maximum: ``limits.cartesian_speed``).
            start_speed: TCP speed along the line at its start, m/s: a line entered moving, from a
                motion that ends at its start with the matching joint velocities.
            end_speed: TCP speed along the line at its end, m/s: a via point passed moving.

        Raises:
            UnreachablePoseError: if IK fails somewhere along the line (the message says where), or a
                line with a speed at an end needs joint rates beyond the limits (it cannot be slowed
                down without changing that speed).
            ValueError: if the goal is not a rigid transform or a speed is out of range.
        """
        lim = self.limits
        cap = lim.cartesian_speed
        speed = cap if speed is None else speed
        if not 0.0 < speed <= cap:
            raise ValueError(f"speed must be in (0, {cap}] m/s (the configured TCP speed cap), got {speed}")
        T_goal = np.asarray(T_goal_tcp, dtype=np.float64)
        problem = rigidity_error(T_goal)
        if problem is not None:
            raise ValueError(f"goal pose is not a rigid transform: {problem}")
        start = self.model.joint_vector(q_start)
        self.model.check_joint_limits(start)
        T_start = self.model.fk_tcp(start)
        length = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        angle = rotation_angle(T_start, T_goal)
        if length < 1e-7 and angle < 1e-7:
            return JointTrajectory(times=np.zeros(1), positions=start[None], velocities=np.zeros((1, 7)))
        # Limits of the path parameter s: whichever of translation and rotation is the tighter.
        scale = lim.velocity_scale

        def s_limit(linear: float, angular: float) -> float:
            return min(
                linear / length if length > 0 else math.inf, angular / angle if angle > 0 else math.inf
            )

        s_vel = s_limit(speed * scale, ANGULAR_SPEED * scale)
        s_acc = s_limit(CARTESIAN_ACCELERATION, ANGULAR_ACCELERATION)
        s_jerk = s_limit(CARTESIAN_JERK, ANGULAR_JERK)
        ends = [v / length if length > 0 else 0.0 for v in (start_speed, end_speed)]
        if not all(math.isfinite(v) and 0.0 <= v <= s_vel * (1 + 1e-9) for v in ends):
            raise ValueError(
                f"start and end speeds must be in [0, {speed * scale:.3f}] m/s along this line (the "
                f"speed cap, and the rotation's), got {start_speed} and {end_speed}"
            )
        return self._retimed_line(start, T_start, T_goal, (s_vel, s_acc, s_jerk), (ends[0], ends[1]))

    def _retimed_line(
        self,
        start: NDArray[np.float64],
        T_start: NDArray[np.float64],
        T_goal: NDArray[np.float64],
        s_limits: tuple[float, float, float],
        ends: tuple[float, float],
    ) -> JointTrajectory:
        """The line at the path parameter's velocity, acceleration and jerk limits ``s_limits``, slowed
        down until every joint keeps its limits; a line entered or left moving (``ends``) cannot be."""
        s_vel, s_acc, s_jerk = s_limits
        slowdown = 1.0
        for _ in range(_MAX_RETIMES):
            traj = self._follow_line(
                start,
                T_start,
                T_goal,
                velocity=s_vel / slowdown,
                acceleration=s_acc / slowdown**2,
                jerk=s_jerk / slowdown**3,
                ends=ends,
            )
            excess = self._limit_excess(traj)
            if excess <= 1.0:
                return traj
            if any(ends):
                raise UnreachablePoseError(
                    f"the straight line to {np.round(T_goal[:3, 3], 4).tolist()} entered or left moving "
                    f"needs joint rates {excess:.2f}x the limits"
                )
            # Slowing time by k divides velocities by k, accelerations by k^2 and jerks by k^3.
            slowdown *= excess * 1.02
        raise UnreachablePoseError(
            f"the straight line to {np.round(T_goal[:3, 3], 4).tolist()} needs joint rates beyond the limits "
            f"even {slowdown:.1f}x slower than the Cartesian limits allow (close to a singularity?)"
        )

    def move_through(
        self, q_start: ArrayLike, waypoints: list[Matrix4], *, speed: float | None = None
    ) -> JointTrajectory:
        """Straight-line moves through ``waypoints`` in order, stopping at each one."""
        if not waypoints:
            raise ValueError("move_through needs at least one waypoint")
        traj = self.move_linear(q_start, waypoints[0], speed=speed)
        for T in waypoints[1:]:
            traj = traj.then(self.move_linear(traj.end, T, speed=speed))
        return traj

    def _follow_line(
        self,
        start: NDArray[np.float64],
        T_start: Matrix4,
        T_goal: Matrix4,
        *,
        velocity: float,
        acceleration: float,
        jerk: float,
        ends: tuple[float, float] = (0.0, 0.0),
    ) -> JointTrajectory:
        """IK samples along the line, timed by a profile of s with these limits and ``ends``: the rates
        of s at its start and end (1/s; zero: at rest)."""
        profile = _time_optimal(
            [0.0],
            [1.0],
            velocity=[velocity],
            acceleration=[acceleration],
            jerk=[jerk],
            start_velocity=[ends[0]],
            goal_velocity=[ends[1]],
        )
        times = _sample_times(profile.duration, self.limits.sample_period)
        p0, p1 = T_start[:3, 3], T_goal[:3, 3]
        rotvec = _log_rotation(T_start[:3, :3].T @ T_goal[:3, :3])
        positions = np.empty((times.size, 7))
        q = start
        for i, t in enumerate(times):
            s = min(max(profile.at_time(float(t))[0][0], 0.0), 1.0)
            T = np.eye(4)
            T[:3, :3] = T_start[:3, :3] @ _exp_rotation(s * rotvec)
            T[:3, 3] = p0 + s * (p1 - p0)
            try:
                # Strictly local (no restarts): a jump to another IK branch would not be a straight line.
                q = self.model.ik_local(T, q, pos_tol=_LINE_POS_TOL, rot_tol=_LINE_ROT_TOL)
            except UnreachablePoseError as err:
                raise UnreachablePoseError(
                    f"straight line from {np.round(p0, 4).tolist()} to {np.round(p1, 4).tolist()} leaves the "
                    f"arm's reach at {100 * s:.0f}% of the way ({np.round(T[:3, 3], 4).tolist()}): {err}"
                ) from err
            positions[i] = q
        # A non-trivial line always has at least the first and the last sample.
        # Second-order differences, also at the ends: a line entered or left moving hands its end state
        # to a joint move, which must match it closely for the blend to stay within the jerk limits.
        order: Literal[1, 2] = 2 if times.size > 2 else 1
        velocities = np.asarray(np.gradient(positions, times, axis=0, edge_order=order), dtype=np.float64)
        if ends[0] == 0.0:
            velocities[0] = 0.0  # the profile starts at rest
        if ends[1] == 0.0:
            velocities[-1] = 0.0
        accelerations = np.asarray(np.gradient(velocities, times, axis=0, edge_order=order), dtype=np.float64)
        return JointTrajectory(
            times=times, positions=positions, velocities=velocities, accelerations=accelerations
        )

    def _limit_excess(self, traj: JointTrajectory) -> float:
        """How many times slower the trajectory must run to respect every joint limit (<= 1: fine)."""
        lim = self.limits
        vel, acc, jerk = (np.abs(d).max(axis=0) if d.size else np.zeros(7) for d in finite_differences(traj))
        ratios = (
            vel / (np.asarray(lim.max_velocity) * lim.velocity_scale),
            np.sqrt(acc / np.asarray(lim.max_acceleration)),
            np.cbrt(jerk / np.asarray(lim.max_jerk)),
        )
        return float(max(r.max() for r in ratios))


def _log_rotation(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector (axis * angle) of a rotation matrix."""
    return np.asarray(pin.log3(R), dtype=np.float64)


def _exp_rotation(rotvec: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of a rotation vector."""
    return np.asarray(pin.exp3(rotvec), dtype=np.float64)
