"""The safety layer refuses every violation, on every backend, before a command reaches the device."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pydantic
import pytest
import yaml

from hardware.config import CellConfig
from hardware.errors import SafetyViolation
from hardware.kinematics import RobotModel
from hardware.motion import MotionPlanner
from hardware.safety import SafeArm, SafetyBox, SafetyConfig
from hardware.transforms import make_transform, top_down_rotation
from hardware.types import JointTrajectory
from tests.hardware.test_contract import ARM_BACKENDS, HOME, Rig, flexiv_arm, sim_arm

GOOD_T = make_transform(top_down_rotation(0.3), [0.06, 0.0, 0.04])


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@pytest.fixture(params=ARM_BACKENDS)
def rig(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch, model: RobotModel) -> Iterator[Rig]:
    rig = flexiv_arm(monkeypatch, model) if request.param == "flexiv" else sim_arm(monkeypatch)
    rig.device.connect()
    yield rig
    rig.device.disconnect()
    for step in rig.cleanup:
        step()


def planned(model: RobotModel, q_goal: np.ndarray, q_start: np.ndarray = HOME) -> JointTrajectory:
    return MotionPlanner(model, CellConfig().motion).move_joints(q_start, q_goal)


def linear(q0: np.ndarray, q1: np.ndarray, duration: float) -> JointTrajectory:
    """Constant-velocity joint path (bypasses the planner, which would refuse the limit violations)."""
    times = np.linspace(0.0, duration, 121)
    s = times / duration
    positions = q0 + np.outer(s, q1 - q0)
    velocities = np.tile((q1 - q0) / duration, (len(times), 1))
    return JointTrajectory(times=times, positions=positions, velocities=velocities)


def write(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data) if path.suffix == ".json" else yaml.safe_dump(data))
    return path


def below_table(model: RobotModel) -> np.ndarray:
    target = make_transform(top_down_rotation(0.0), [0.6, 0.0, 0.002])
    return model.ik(target, HOME)


# Each case: (SafeArm keyword overrides, trajectory builder, expected words in the message).
Case = tuple[dict[str, object], Callable[[RobotModel, Path], JointTrajectory], str]
CASES: dict[str, Case] = {
    "outside the box": ({}, lambda m, _: planned(m, HOME + np.array([-1.6, 0, 0, 0, 0, 0, 0])), "safety box"),
    "below the table": ({}, lambda m, _: planned(m, below_table(m)), "below the table"),
    "joint soft limit": (
        {},
        lambda m, _: linear(HOME, HOME + np.array([0, 0, 0, 0, 0, 0, 3.0]), duration=2.0),
        "joint7",
    ),
    "speed scale": (
        {"config": SafetyConfig(velocity_scale=0.5)},
        lambda m, _: planned(m, HOME + np.array([0.8, 0, 0, 0, 0, 0, 0])),
        "speed scale 0.5",
    ),
    "start far from the arm": ({}, lambda m, _: planned(m, HOME + 0.25, HOME + 0.2), "starts"),
    "no calibration configured": (
        {"require_calibration": True},
        lambda m, _: planned(m, HOME + 0.05),
        "none",
    ),
    "calibration file missing": (
        {"require_calibration": True, "calibration_file": "missing.json"},
        lambda m, _: planned(m, HOME + 0.05),
        "does not exist",
    ),
    "calibration does not parse": (
        {"require_calibration": True, "calibration_file": "broken.yaml"},
        lambda m, _: planned(m, HOME + 0.05),
        "does not parse",
    ),
    "calibration not rigid": (
        {"require_calibration": True, "calibration_file": "scaled.json"},
        lambda m, _: planned(m, HOME + 0.05),
        "not rigid",
    ),
    "calibration without a matrix": (
        {"require_calibration": True, "calibration_file": "empty.json"},
        lambda m, _: planned(m, HOME + 0.05),
        "no 4x4 transform",
    ),
}


def calibration_files(tmp_path: Path) -> None:
    (tmp_path / "broken.yaml").write_text("T: [[1, 0, 0, 0], [0, 1")
    write(tmp_path / "scaled.json", {"T": (2.0 * np.eye(4)).tolist()})
    write(tmp_path / "empty.json", {"mode": "eye_in_hand"})
    write(tmp_path / "good.json", {"T": GOOD_T.tolist()})


@pytest.mark.parametrize("case", list(CASES))
def test_each_violation_is_refused_before_the_device_sees_a_command(
    rig: Rig, model: RobotModel, tmp_path: Path, case: str
) -> None:
    overrides, build, words = CASES[case]
    calibration_files(tmp_path)
    kwargs: dict[str, Any] = {"config": SafetyConfig(), "require_calibration": False, **overrides}
    if "calibration_file" in kwargs:
        kwargs["calibration_file"] = tmp_path / str(kwargs["calibration_file"])
    arm = SafeArm(rig.device, model=model, **kwargs)
    q_before = arm.joint_positions()
    trajectory = build(model, tmp_path)
    with pytest.raises(SafetyViolation, match=words):
        arm.execute(trajectory)
    assert rig.motion_commands() == 0
    np.testing.assert_allclose(arm.joint_positions(), q_before, atol=1e-9)


@pytest.mark.parametrize("name", ["good.json", "good.yaml", "nested.yaml"])
def test_a_safe_trajectory_with_a_valid_calibration_reaches_the_device(
    rig: Rig, model: RobotModel, tmp_path: Path, name: str
) -> None:
    if name == "good.yaml":
        write(tmp_path / name, {"matrix": GOOD_T.tolist(), "date": "2025-01-02T03:04:05+00:00"})
    elif name == "nested.yaml":  # the layout the calibration package writes
        write(tmp_path / name, {"mode": "eye_in_hand", "transform": {"matrix": GOOD_T.tolist()}})
    else:
        write(tmp_path / name, {"T": GOOD_T.tolist()})
    arm = SafeArm(
        rig.device,
        SafetyConfig(velocity_scale=0.5),
        model=model,
        calibration_file=tmp_path / name,
        require_calibration=True,
    )
    trajectory = MotionPlanner(
        model, CellConfig().motion.model_copy(update={"velocity_scale": 0.5})
    ).move_joints(HOME, HOME + 0.1)
    arm.execute(trajectory)
    assert rig.motion_commands() > 0
    np.testing.assert_allclose(arm.joint_positions(), trajectory.end, atol=3e-3)
    arm.stop()


def test_the_table_margin_and_table_height_are_respected(model: RobotModel) -> None:
    from hardware.pybullet.cell import build_sim_cell

    cell = build_sim_cell(CellConfig())
    try:
        q_low = below_table(model)  # TCP at z = 2 mm
        low = SafeArm(cell.arm, SafetyConfig(table_margin=0.001), model=model)
        low.check_joints(q_low)  # 2 mm is above a 1 mm margin
        raised = SafeArm(cell.arm, SafetyConfig(table_margin=0.001), model=model, table_height=0.05)
        with pytest.raises(SafetyViolation, match="TCP"):
            raised.check_joints(HOME + np.array([0, -0.3, 0, -0.3, 0, 0, 0]))  # TCP at z = 0.034 m
        with pytest.raises(SafetyViolation, match="not finite"):
            low.check_joints(np.full(7, np.nan))
    finally:
        cell.close()


def test_a_path_between_sparse_samples_is_checked_too(model: RobotModel) -> None:
    from hardware.pybullet.cell import build_sim_cell

    cell = build_sim_cell(CellConfig())
    try:
        # The wrist swings the TCP along an arc whose ends are above a 0.12 m table and whose middle is not.
        arm = SafeArm(cell.arm, SafetyConfig(table_margin=0.0), model=model, table_height=0.12)
        q_start, q_mid, q_end = (HOME + np.array([0, 0, 0, 0, 0, d, 0]) for d in (-0.8, -0.5, 0.8))
        assert min(model.fk_tcp(q_start)[2, 3], model.fk_tcp(q_end)[2, 3]) > 0.13
        assert model.fk_tcp(q_mid)[2, 3] < 0.115
        arm.check_joints(q_start)
        arm.check_joints(q_end)
        sparse = JointTrajectory(
            times=np.array([0.0, 2.0]), positions=np.array([q_start, q_end]), velocities=np.zeros((2, 7))
        )
        with pytest.raises(SafetyViolation, match="below the table"):
            arm.check_trajectory(sparse)
    finally:
        cell.close()


def test_safe_cell_puts_the_arm_of_a_copy_of_the_cell_behind_the_limits(tmp_path: Path) -> None:
    from hardware.factory import safe_cell
    from hardware.pybullet.cell import SimCell, build_sim_cell

    sim = build_sim_cell(CellConfig())
    try:
        cell = safe_cell(sim, SafetyConfig(velocity_scale=0.5), calibration_file=tmp_path / "absent.yaml")
        assert isinstance(cell, SimCell) and cell.world is sim.world and cell.gripper is sim.gripper
        assert (
            isinstance(cell.arm, SafeArm) and cell.arm.inner is sim.arm and not isinstance(sim.arm, SafeArm)
        )
        assert cell.arm.config.velocity_scale == 0.5 and cell.arm.model is sim.model
        assert cell.arm.table_height == sim.config.table_height and not cell.arm.require_calibration
        default = safe_cell(sim)
        assert isinstance(default.arm, SafeArm) and default.arm.config == SafetyConfig()
        strict = safe_cell(sim, calibration_file=tmp_path / "absent.yaml", require_calibration=True)
        with pytest.raises(SafetyViolation, match="valid calibration"):
            strict.arm.execute(strict.planner.move_joints(HOME, HOME + 0.05))
    finally:
        sim.close()


def test_stop_and_state_reads_pass_through_unchecked(rig: Rig, model: RobotModel) -> None:
    arm = SafeArm(rig.device, SafetyConfig(), model=model, require_calibration=True)
    assert arm.is_connected and arm.dof == 7
    np.testing.assert_allclose(arm.flange_pose(), rig.device.flange_pose())
    arm.stop()  # never refused, even without a calibration
    assert rig.motion_commands() == 0


def test_safety_config_refuses_impossible_limits() -> None:
    with pytest.raises(pydantic.ValidationError, match="x_min"):
        SafetyBox(x_min=0.9, x_max=0.1)
    with pytest.raises(pydantic.ValidationError):
        SafetyConfig(velocity_scale=1.5)
    with pytest.raises(pydantic.ValidationError, match="7 positive"):
        SafetyConfig(max_velocity=(1.0, 1.0))
    with pytest.raises(pydantic.ValidationError):
        SafetyConfig(unknown_limit=1.0)  # type: ignore[call-arg]
