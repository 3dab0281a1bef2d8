"""Rizon 4 kinematics: reference poses, agreement with PyBullet, IK over the workspace, errors."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from adqn.perception.grid import HeightmapSpec
from hardware.errors import JointLimitError, UnreachablePoseError
from hardware.kinematics import DEFAULT_URDF, HOME_JOINTS, SOFT_LOWER, SOFT_UPPER, RobotModel
from hardware.transforms import make_transform, matrix_to_quat, rotation_angle, top_down_rotation


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


def random_joints(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(SOFT_LOWER, SOFT_UPPER, size=(n, 7))


def test_model_has_the_seven_arm_joints(model: RobotModel) -> None:
    assert model.dof == 7
    np.testing.assert_allclose(model.lower, SOFT_LOWER)
    np.testing.assert_allclose(model.upper, SOFT_UPPER)


def test_fk_reproduces_the_published_reference_poses(model: RobotModel) -> None:
    upright = model.fk(np.zeros(7))
    np.testing.assert_allclose(upright[:3, 3], [0.096, -0.113, 1.255], atol=1e-3)
    np.testing.assert_allclose(upright[:3, 2], [1.0, 0.0, 0.0], atol=1e-9)

    home = model.fk(HOME_JOINTS)
    np.testing.assert_allclose(home[:3, 3], [0.687, -0.113, 0.327], atol=1e-3)
    np.testing.assert_allclose(home[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)
    quat = matrix_to_quat(home)
    expected = np.array([0.0, 1.0, 0.0, 0.0])
    assert min(np.abs(quat - expected).max(), np.abs(quat + expected).max()) < 1e-6


def test_tcp_is_between_the_fingertips_and_home_is_the_yaw_zero_grasp(model: RobotModel) -> None:
    for q in (HOME_JOINTS, np.zeros(7), np.full(7, 0.3)):
        T_flange_tcp = np.linalg.inv(model.fk(q)) @ model.fk_tcp(q)
        np.testing.assert_allclose(T_flange_tcp[:3, 3], [0.0, 0.0, 0.20], atol=1e-12)
        np.testing.assert_allclose(T_flange_tcp, model.T_flange_tcp, atol=1e-12)
    # The gripper is mounted so that the home orientation is top_down_rotation(0).
    assert rotation_angle(model.fk_tcp(HOME_JOINTS), top_down_rotation(0.0)) < 1e-9


def test_configured_tcp_offset_moves_the_tcp_along_the_flange_axis() -> None:
    model = RobotModel(tcp_offset=0.25)
    q = np.array([0.2, -0.5, 0.1, 1.4, -0.2, 0.9, 0.4])
    T_flange_tcp = np.linalg.inv(model.fk(q)) @ model.fk_tcp(q)
    np.testing.assert_allclose(T_flange_tcp[:3, 3], [0.0, 0.0, 0.25], atol=1e-12)
    with pytest.raises(ValueError, match="tcp_offset"):
        RobotModel(tcp_offset=-0.1)


def test_fk_matches_pybullet_on_the_same_urdf(model: RobotModel) -> None:
    client = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(
            str(DEFAULT_URDF),
            useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        joints, links = {}, {}
        for index in range(pybullet.getNumJoints(robot, physicsClientId=client)):
            info = pybullet.getJointInfo(robot, index, physicsClientId=client)
            joints[info[1].decode()] = index
            links[info[12].decode()] = index
        arm = [joints[f"joint{i}"] for i in range(1, 8)]
        for q in random_joints(np.random.default_rng(1), 100):
            for index, value in zip(arm, q, strict=True):
                pybullet.resetJointState(robot, index, float(value), physicsClientId=client)
            for name, T in (("flange", model.fk(q)), ("tcp", model.fk_tcp(q))):
                state = pybullet.getLinkState(
                    robot, links[name], computeForwardKinematics=True, physicsClientId=client
                )
                # Indices 4 and 5 are the URDF link frame; 0 and 1 would be the inertial frame.
                np.testing.assert_allclose(state[4], T[:3, 3], atol=1e-6)
                R_bullet = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                assert rotation_angle(R_bullet, T) < 1e-6
    finally:
        pybullet.disconnect(physicsClientId=client)


def test_jacobian_matches_finite_differences(model: RobotModel) -> None:
    q = np.array([0.3, -0.6, 0.2, 1.5, -0.4, 0.8, 0.5])
    for frame, fk in (("tcp", model.fk_tcp), ("flange", model.fk)):
        J = model.jacobian(q, frame)  # type: ignore[arg-type]
        assert J.shape == (6, 7)
        eps = 1e-6
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = eps
            T_plus, T_minus = fk(q + dq), fk(q - dq)
            np.testing.assert_allclose((T_plus[:3, 3] - T_minus[:3, 3]) / (2 * eps), J[:3, j], atol=1e-6)
            # Angular velocity in base axes: skew part of dR R^T.
            W = (T_plus[:3, :3] - T_minus[:3, :3]) / (2 * eps) @ fk(q)[:3, :3].T
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, j], atol=1e-6)


def test_top_down_grasps_are_reachable_over_the_whole_workspace(model: RobotModel) -> None:
    spec = HeightmapSpec()
    centres = [(i + 0.5) * spec.height / 8 for i in range(8)]
    # The 8 distinct grasp yaws k * 22.5 deg, folded into (-pi/2, pi/2] as the grasp actions are.
    yaws = [k * math.pi / 8 - (math.pi if k * math.pi / 8 > math.pi / 2 else 0.0) for k in range(8)]
    failures = []
    for row in centres:
        for col in centres:
            for height in (0.0, 0.15):
                position = spec.pixel_to_base(row, col, height)
                for yaw in yaws:
                    target = make_transform(top_down_rotation(yaw), position)
                    try:
                        # Local solving from home only: a restart could land on an awkward far branch.
                        q = model.ik(target, HOME_JOINTS, restarts=0)
                    except UnreachablePoseError as err:
                        failures.append(f"{position.round(3).tolist()} yaw {math.degrees(yaw):.1f}: {err}")
                        continue
                    assert np.all(q >= SOFT_LOWER) and np.all(q <= SOFT_UPPER)
                    reached = model.fk_tcp(q)
                    assert np.linalg.norm(reached[:3, 3] - position) < 1e-4
                    assert rotation_angle(reached, target) < 1e-3
    assert not failures, "\n".join(failures)


def test_ik_round_trip_and_stays_near_the_seed(model: RobotModel) -> None:
    rng = np.random.default_rng(2)
    for _ in range(30):
        q_true = np.clip(HOME_JOINTS + rng.normal(0.0, 0.4, 7), SOFT_LOWER, SOFT_UPPER)
        target = model.fk_tcp(q_true)
        seed = np.clip(q_true + rng.normal(0.0, 0.1, 7), SOFT_LOWER, SOFT_UPPER)
        q = model.ik(target, seed)
        reached = model.fk_tcp(q)
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) < 1e-4
        assert rotation_angle(reached, target) < 1e-3
        # The redundancy is resolved toward the seed: no branch or wrist flip.
        assert np.abs(q - seed).max() < 0.5


def test_local_ik_is_ik_without_restarts_and_its_checks(model: RobotModel) -> None:
    # A straight line's samples (motion.MotionPlanner._follow_line) solve each from the one before.
    q = model.ik_top_down([0.55, 0.05, 0.2], 0.3, HOME_JOINTS)
    for z in np.linspace(0.2, 0.02, 12):
        target = make_transform(top_down_rotation(0.3), [0.55, 0.05, z])
        checked = model.ik(target, q, pos_tol=1e-4, rot_tol=1e-3, restarts=0)
        local = model.ik_local(target, q, pos_tol=1e-4, rot_tol=1e-3)
        np.testing.assert_array_equal(local, checked)
        q = local
    with pytest.raises(UnreachablePoseError, match="did not converge"):
        model.ik_local(
            make_transform(top_down_rotation(0.0), [0.05, 0.0, 0.1]), q, pos_tol=1e-4, rot_tol=1e-3
        )


def test_ik_raises_for_targets_out_of_reach(model: RobotModel) -> None:
    far = make_transform(top_down_rotation(0.0), [1.5, 0.0, 0.3])
    with pytest.raises(UnreachablePoseError, match="workspace sphere"):
        model.ik(far, HOME_JOINTS)
    assert not model.is_reachable(far)
    # Inside the sphere but inside the robot's own column: no solution within the soft limits.
    column = make_transform(top_down_rotation(0.0), [0.05, 0.0, 0.1])
    with pytest.raises(UnreachablePoseError, match=r"did not converge.*mm.*deg"):
        model.ik(column, HOME_JOINTS)
    assert model.is_reachable(make_transform(top_down_rotation(0.4), [0.6, 0.1, 0.05]))


def test_ik_top_down_gives_the_requested_grasp(model: RobotModel) -> None:
    q = model.ik_top_down([0.5, -0.1, 0.02], 1.2, HOME_JOINTS)
    T = model.fk_tcp(q)
    np.testing.assert_allclose(T[:3, 3], [0.5, -0.1, 0.02], atol=1e-4)
    assert rotation_angle(T, top_down_rotation(1.2)) < 1e-3


def test_joint_limits_are_enforced_with_the_joint_named(model: RobotModel) -> None:
    model.check_joint_limits(HOME_JOINTS)
    q = HOME_JOINTS.copy()
    q[3] = math.radians(160.0)
    with pytest.raises(JointLimitError, match=r"joint4 = 160\.0 deg .*\[-107\.0, 154\.0\]"):
        model.check_joint_limits(q)
    with pytest.raises(ValueError, match="7 finite joint angles"):
        model.check_joint_limits([0.0, 0.0])
    with pytest.raises(ValueError, match="not a rigid transform"):
        model.ik(np.ones((4, 4)), HOME_JOINTS)
