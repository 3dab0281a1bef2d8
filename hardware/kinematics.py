"""Rizon 4 kinematics on pinocchio: forward kinematics, Jacobians and a limit-aware IK.

The model is built from the project's URDF with the two finger joints locked, so it has exactly the
seven arm joints. Inverse kinematics is damped least squares clamped to the soft joint limits, with a
null-space pull toward the seed so the redundant seventh degree of freedom stays where the arm already
is (no elbow or wrist flips between neighbouring samples of a Cartesian line).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from hardware.errors import JointLimitError, UnreachablePoseError
from hardware.transforms import Matrix4, make_transform, rigidity_error, top_down_rotation

DEFAULT_URDF: Path = Path(__file__).parent / "assets" / "rizon4.urdf"
ARM_JOINTS = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "joint7")
FINGER_JOINTS = ("left_finger_joint", "right_finger_joint")
# Soft limits (rad): the controller is commanded within these; it faults at the URDF's hard limits.
SOFT_LOWER = np.array([-2.7925, -2.2689, -2.9671, -1.8675, -2.9671, -1.3963, -2.9671])
SOFT_UPPER = np.array([2.7925, 2.2689, 2.9671, 2.6878, 2.9671, 4.5379, 2.9671])
HOME_JOINTS = np.deg2rad([0.0, -40.0, 0.0, 90.0, 0.0, 40.0, 0.0])
# Published workspace sphere of the flange: radius 0.89 m about a point 0.365 m above the base.
WORKSPACE_CENTER = np.array([0.0, 0.0, 0.365])
WORKSPACE_RADIUS = 0.890
# The sphere is a round published figure (the straight arm reaches 0.902 m), so IK still tries targets
# just outside it and refuses at once only beyond this margin.
_SPHERE_MARGIN = 0.03

_DAMPING_SQ = (
    1e-6  # Levenberg damping (m^2 / rad^2): small, so steps are Gauss-Newton away from singularities
)
_NULL_GAIN = 0.1  # fraction of the distance to the preferred posture closed per iteration in the null space
_MAX_STEP_POS = 0.10  # m; larger task errors are clipped so far targets do not throw the arm around
_MAX_STEP_ROT = 0.5  # rad
_RESTARTS = 8
_URDF_TCP_FRAME = "tcp"


class RobotModel:
    """Kinematic model of the Rizon 4 with its gripper, in the base frame.

    Args:
        urdf_path: the robot description (defaults to the project's Rizon 4 + 2F-85 URDF).
        tcp_offset: flange-to-TCP distance along the flange z axis, m. The URDF's ``tcp`` link sits at
            0.20 m; another value adds an operational frame at that offset.

    Raises:
        FileNotFoundError: if the URDF does not exist.
        ValueError: if the URDF lacks the Rizon 4 joints or frames, or ``tcp_offset`` is not positive.
    """

    def __init__(self, urdf_path: Path = DEFAULT_URDF, *, tcp_offset: float = 0.20) -> None:
        if not Path(urdf_path).is_file():
            raise FileNotFoundError(f"robot description {urdf_path} does not exist")
        if not (math.isfinite(tcp_offset) and tcp_offset > 0.0):
            raise ValueError(f"tcp_offset must be a positive distance in metres, got {tcp_offset}")
        full = pin.buildModelFromUrdf(str(urdf_path))
        locked = [full.getJointId(name) for name in FINGER_JOINTS if full.existJointName(name)]
        model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        names = tuple(model.names[1:])
        if names != ARM_JOINTS:
            raise ValueError(f"{urdf_path}: expected the arm joints {ARM_JOINTS}, found {names}")
        for frame in ("flange", _URDF_TCP_FRAME):
            if not model.existFrame(frame):
                raise ValueError(f"{urdf_path}: no frame named {frame!r}")
        self._flange_id = model.getFrameId("flange")
        flange = model.frames[self._flange_id]
        urdf_tcp = model.frames[model.getFrameId(_URDF_TCP_FRAME)]
        urdf_flange_tcp = flange.placement.actInv(urdf_tcp.placement)
        if abs(urdf_flange_tcp.translation[2] - tcp_offset) < 1e-9:
            self._tcp_id = model.getFrameId(_URDF_TCP_FRAME)
        else:
            # Same orientation as the URDF's tcp (the gripper's axes), only the distance differs.
            offset = pin.SE3(urdf_flange_tcp.rotation, np.array([0.0, 0.0, tcp_offset]))
            frame = pin.Frame(
                "tcp_configured", flange.parentJoint, flange.placement * offset, pin.FrameType.OP_FRAME
            )
            self._tcp_id = model.addFrame(frame, False)
        self.tcp_offset = tcp_offset
        self.T_flange_tcp: Matrix4 = np.array(
            flange.placement.actInv(model.frames[self._tcp_id].placement).homogeneous
        )
        self.model = model
        self.data = model.createData()

    @property
    def dof(self) -> int:
        """Number of arm joints (7)."""
        return int(self.model.nq)

    @property
    def lower(self) -> NDArray[np.float64]:
        """Soft lower joint limits, rad."""
        return SOFT_LOWER.copy()

    @property
    def upper(self) -> NDArray[np.float64]:
        """Soft upper joint limits, rad."""
        return SOFT_UPPER.copy()

    def _frame_pose(self, q: ArrayLike, frame_id: int) -> pin.SE3:
        qv = self.joint_vector(q)
        pin.forwardKinematics(self.model, self.data, qv)
        return pin.updateFramePlacement(self.model, self.data, frame_id)

    def fk(self, q: ArrayLike) -> Matrix4:
        """T_base_flange at joint angles ``q`` (rad)."""
        return np.array(self._frame_pose(q, self._flange_id).homogeneous)

    def fk_tcp(self, q: ArrayLike) -> Matrix4:
        """T_base_tcp at joint angles ``q`` (rad)."""
        return np.array(self._frame_pose(q, self._tcp_id).homogeneous)

    def jacobian(self, q: ArrayLike, frame: Literal["flange", "tcp"] = "tcp") -> NDArray[np.float64]:
        """6 x 7 geometric Jacobian of ``frame``, expressed in base axes at the frame origin.

        Rows are (linear velocity, angular velocity).
        """
        if frame not in ("flange", "tcp"):
            raise ValueError(f"frame must be 'flange' or 'tcp', got {frame!r}")
        frame_id = self._flange_id if frame == "flange" else self._tcp_id
        qv = self.joint_vector(q)
        return np.array(
            pin.computeFrameJacobian(self.model, self.data, qv, frame_id, pin.LOCAL_WORLD_ALIGNED)
        )

    def check_joint_limits(self, q: ArrayLike) -> None:
        """Refuse joint angles outside the soft limits.

        Raises:
            JointLimitError: naming the first offending joint, its value and its soft range in degrees.
            ValueError: if ``q`` is not 7 finite numbers.
        """
        qv = self.joint_vector(q)
        for name, value, lo, hi in zip(ARM_JOINTS, qv, SOFT_LOWER, SOFT_UPPER, strict=True):
            if not lo <= value <= hi:
                raise JointLimitError(
                    f"{name} = {math.degrees(value):.1f} deg is outside its soft range "
                    f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
                )

    def ik(
        self,
        T_base_tcp: ArrayLike,
        q_seed: ArrayLike,
        *,
        pos_tol: float = 1e-4,
        rot_tol: float = 1e-3,
        max_iters: int = 200,
        restarts: int = _RESTARTS,
    ) -> NDArray[np.float64]:
        """Joint angles within the soft limits that put the TCP at ``T_base_tcp``.

        Starts from ``q_seed``; if that does not converge, retries from the home posture and from random
        postures within the soft limits (deterministic sequence), always pulling toward the seed in the
        null space so the answer stays close to it.

        Args:
            T_base_tcp: 4x4 target pose of the TCP in the base frame.
            q_seed: 7 joint angles (rad) to start from; the result stays near them.
            pos_tol: position tolerance, m.
            rot_tol: orientation tolerance, rad.
            max_iters: iterations per attempt.
            restarts: extra attempts after the seed (0 for strictly local solving, as on Cartesian lines).

        Returns:
            The 7 joint angles, rad.

        Raises:
            UnreachablePoseError: well outside the published workspace sphere, or no attempt converged
                (the message gives the best residual in mm and deg and which joints sat at their limits).
            ValueError: if the pose is not a rigid transform, the seed is not 7 finite numbers or a
                tolerance or count is out of range.
        """
        _check_ik_options(pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters, restarts=restarts)
        T = np.asarray(T_base_tcp, dtype=np.float64)
        problem = rigidity_error(T)
        if problem is not None:
            raise ValueError(f"IK target is not a rigid transform: {problem}")
        seed = np.clip(self.joint_vector(q_seed), SOFT_LOWER, SOFT_UPPER)
        return self._converged(
            T, seed, pos_tol=pos_tol, rot_tol=rot_tol, max_iters=max_iters, restarts=restarts
        )

    def ik_local(
        self, T_base_tcp: Matrix4, q_seed: NDArray[np.float64], *, pos_tol: float, rot_tol: float
    ) -> NDArray[np.float64]:
        """:meth:`ik` from ``q_seed`` alone (no restarts) for a target the caller built as a rigid
        transform and a seed it got from IK (a planner's samples along a line): the same answer, without
        checking them again.

        Raises:
            UnreachablePoseError: as :meth:`ik`.
        """
        seed = np.clip(q_seed, SOFT_LOWER, SOFT_UPPER)
        return self._converged(T_base_tcp, seed, pos_tol=pos_tol, rot_tol=rot_tol, max_iters=200, restarts=0)

    def _converged(
        self,
        T: Matrix4,
        seed: NDArray[np.float64],
        *,
        pos_tol: float,
        rot_tol: float,
        max_iters: int,
        restarts: int,
    ) -> NDArray[np.float64]:
        """The first attempt from ``restarts + 1`` starts that converges to ``T``; see :meth:`ik`."""
        sphere = self._reach_note(T)
        target = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
        starts = _ik_starts(seed, restarts)
        best_q, best_err = seed, (math.inf, math.inf)
        for start in starts:
            q, pos_err, rot_err = self._solve(target, start, seed, pos_tol, rot_tol, max_iters)
            if pos_err <= pos_tol and rot_err <= rot_tol:
                return q
            if pos_err + 0.1 * rot_err < best_err[0] + 0.1 * best_err[1]:
                best_q, best_err = q, (pos_err, rot_err)
        at_limit = [
            name
            for name, value, lo, hi in zip(ARM_JOINTS, best_q, SOFT_LOWER, SOFT_UPPER, strict=True)
            if min(value - lo, hi - value) < 1e-3
        ]
        limits = f"; joints at their soft limits: {', '.join(at_limit)}" if at_limit else ""
        raise UnreachablePoseError(
            f"IK did not converge to TCP {np.round(T[:3, 3], 4).tolist()} after {len(starts)} attempt(s): "
            f"best residual {best_err[0] * 1e3:.2f} mm, {math.degrees(best_err[1]):.2f} deg{limits}{sphere}"
        )

    def _reach_note(self, T: Matrix4) -> str:
        """What an IK failure message adds when the flange of ``T`` lies outside the workspace sphere.

        Raises:
            UnreachablePoseError: if it lies well outside, where no attempt could converge.
        """
        flange_pos = T[:3, 3] - self.tcp_offset * T[:3, 2]
        reach = float(np.linalg.norm(flange_pos - WORKSPACE_CENTER))
        sphere = (
            f"; the flange would be {reach:.3f} m from the shoulder point, outside the "
            f"{WORKSPACE_RADIUS} m workspace sphere"
            if reach > WORKSPACE_RADIUS
            else ""
        )
        if reach > WORKSPACE_RADIUS + _SPHERE_MARGIN:
            raise UnreachablePoseError(f"target TCP {np.round(T[:3, 3], 3).tolist()} is out of reach{sphere}")
        return sphere

    def _solve(
        self,
        target: pin.SE3,
        start: NDArray[np.float64],
        preferred: NDArray[np.float64],
        pos_tol: float,
        rot_tol: float,
        max_iters: int,
    ) -> tuple[NDArray[np.float64], float, float]:
        """One damped least-squares run; returns (q, position error m, rotation error rad)."""
        model, data, fid = self.model, self.data, self._tcp_id
        q = start.copy()
        pos_err = rot_err = math.inf
        for _ in range(max_iters):
            # computeFrameJacobian runs forward kinematics, so the frame pose below is current.
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            current = pin.updateFramePlacement(model, data, fid)
            e_pos = target.translation - current.translation
            e_rot = current.rotation @ pin.log3(current.rotation.T @ target.rotation)
            pos_err, rot_err = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
            if pos_err <= pos_tol and rot_err <= rot_tol:
                break
            if pos_err > _MAX_STEP_POS:
                e_pos *= _MAX_STEP_POS / pos_err
            if rot_err > _MAX_STEP_ROT:
                e_rot *= _MAX_STEP_ROT / rot_err
            # Damped pseudo-inverse from the SVD; the seventh right-singular vector spans the exact null
            # space, so the posture pull never leaks into the task and tight tolerances stay reachable.
            U, sv, Vt = np.linalg.svd(J)
            step = Vt[:6].T @ ((sv / (sv * sv + _DAMPING_SQ)) * (U.T @ np.concatenate([e_pos, e_rot])))
            null = Vt[6]
            step += null * (null @ (_NULL_GAIN * (preferred - q)))
            q = np.clip(q + step, SOFT_LOWER, SOFT_UPPER)
        return q, pos_err, rot_err

    def is_reachable(self, T_base_tcp: ArrayLike, q_seed: ArrayLike | None = None) -> bool:
        """Whether IK finds a solution within the soft limits (seeded from home unless given)."""
        try:
            self.ik(T_base_tcp, HOME_JOINTS if q_seed is None else q_seed)
        except UnreachablePoseError:
            return False
        return True

    def ik_top_down(self, position: ArrayLike, yaw: float, q_seed: ArrayLike) -> NDArray[np.float64]:
        """IK for a TCP pointing straight down at ``position`` with its jaw axis at ``yaw`` (rad)."""
        return self.ik(make_transform(top_down_rotation(yaw), position), q_seed)

    def joint_vector(self, q: ArrayLike) -> NDArray[np.float64]:
        """``q`` as a float64 vector of the arm's joint angles.

        Raises:
            ValueError: if it is not ``dof`` finite numbers.
        """
        qv = np.asarray(q, dtype=np.float64).reshape(-1)
        if qv.shape != (self.model.nq,) or not np.isfinite(qv).all():
            raise ValueError(
                f"expected {self.model.nq} finite joint angles (rad), got {np.asarray(q).tolist()}"
            )
        return qv


def _check_ik_options(*, pos_tol: float, rot_tol: float, max_iters: int, restarts: int) -> None:
    """Raise ValueError unless the tolerances are positive and the counts in range."""
    if not (pos_tol > 0.0 and rot_tol > 0.0 and max_iters >= 1 and restarts >= 0):
        raise ValueError(
            f"need pos_tol > 0, rot_tol > 0, max_iters >= 1 and restarts >= 0; got {pos_tol}, {rot_tol}, "
            f"{max_iters}, {restarts}"
        )


def _ik_starts(seed: NDArray[np.float64], restarts: int) -> list[NDArray[np.float64]]:
    """The seed, then home, then random postures within the soft limits: ``restarts + 1`` in all."""
    starts = [seed, HOME_JOINTS.copy()][: restarts + 1]
    if restarts <= 1:
        return starts
    rng = np.random.default_rng(0)  # a fixed sequence keeps results repeatable
    starts += [rng.uniform(SOFT_LOWER, SOFT_UPPER) for _ in range(max(0, restarts - 1))]
    return starts
