"""Checks on a physical cell, skipped unless pytest runs with ``--hardware --cell cell.yaml``.

They connect the real devices described by the cell YAML, read the joints, compare the robot's flange
pose with the URDF's FK, capture a frame from every camera and open and close the gripper. The only
motion is the gripper's; the arm is enabled and holds its posture.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from hardware.cell import Cell
from hardware.real_config import RealCellConfig, load_cell_config

pytestmark = pytest.mark.hardware


@pytest.fixture(scope="module")
def config(request: pytest.FixtureRequest) -> RealCellConfig:
    path = request.config.getoption("--cell")
    if path is None:
        raise pytest.UsageError("--hardware needs --cell pointing at the real cell's YAML")
    loaded = load_cell_config(path)
    if not isinstance(loaded, RealCellConfig):
        raise pytest.UsageError(f"{path} has no `real:` section describing the devices")
    return loaded


@pytest.fixture(scope="module")
def cell(config: RealCellConfig) -> Iterator[Cell]:
    from hardware.factory import build_cell

    # These checks do not move the arm, so they also run before the first calibration.
    cell = build_cell("real", config, require_calibration=False)
    with cell:
        yield cell


# First in the file: doctor opens its own connections, and the RDK and the cameras allow only one each,
# so it must run before the module's cell connects.
def test_doctor_finds_nothing_to_fix(config: RealCellConfig) -> None:
    from hardware.factory import doctor

    failed = [check for check in doctor(config) if not check.ok]
    assert failed == [], "\n".join(f"{c.name}: {c.detail} -> {c.fix}" for c in failed)


def test_joints_are_read_within_the_soft_limits(cell: Cell) -> None:
    q = cell.arm.joint_positions()
    assert q.shape == (7,) and np.isfinite(q).all()
    cell.model.check_joint_limits(q)


def test_reported_flange_pose_agrees_with_the_urdf(cell: Cell, config: RealCellConfig) -> None:
    from hardware.flexiv.arm import FlexivArm

    flexiv = getattr(cell.arm, "inner", cell.arm)
    assert isinstance(flexiv, FlexivArm)
    agreement = flexiv.fk_agreement()
    assert agreement.position_error <= config.real.robot.fk_position_tolerance
    assert agreement.rotation_error <= config.real.robot.fk_rotation_tolerance
    np.testing.assert_allclose(cell.arm.flange_pose(), cell.model.fk(agreement.joints), atol=5e-3)


def test_every_camera_captures_an_aligned_metric_frame(cell: Cell) -> None:
    for name, camera in cell.cameras.items():
        frame = camera.capture()
        assert frame.camera == name
        assert frame.depth.shape == frame.color.shape[:2]
        valid = frame.depth[np.isfinite(frame.depth) & (frame.depth > 0)]
        assert valid.size > 0.3 * frame.depth.size, f"{name}: only {valid.size} valid depth pixels"
        assert 0.1 < float(np.median(valid)) < 3.0, f"{name}: median depth {np.median(valid)} m"
        assert frame.color.std() > 1.0, f"{name}: the colour image is blank"


def test_gripper_opens_and_closes(cell: Cell) -> None:
    gripper = cell.gripper
    gripper.open()
    assert gripper.state().width > gripper.max_width - 0.005
    gripper.move(gripper.max_width / 2)
    assert abs(gripper.state().width - gripper.max_width / 2) < 0.005
    gripper.grasp()  # the jaws must be empty
    state = gripper.state()
    assert state.width < 0.005 and not state.object_detected, state
    gripper.open()
