"""The example real-cell YAML shipped in hardware/examples loads with the project's loader and names the
devices of the real cell: a Rizon 4, a D435 on its flange, a Robotiq 2F-85 on RS-485; its simulated twin
builds from the same file."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import hardware
from adqn.cli.main import main
from hardware.factory import build_cell
from hardware.real_config import RealCellConfig, load_cell_config
from hardware.robotiq.gripper import RobotiqConfig

EXAMPLE = Path(hardware.__file__).parent / "examples" / "cell.yaml"


@pytest.fixture(scope="module")
def config() -> RealCellConfig:
    loaded = load_cell_config(EXAMPLE)
    assert isinstance(loaded, RealCellConfig)
    return loaded


def test_it_names_the_real_cell_s_devices(config: RealCellConfig) -> None:
    real = config.real
    assert real.robot.serial.startswith("Rizon4-") and real.robot.rdk_series == "1.9"
    (camera,) = real.cameras
    assert camera.name == "wrist" and camera.serial == "123456789012"  # quoted: stays a string
    assert (camera.depth_width, camera.depth_height) == (848, 480)
    mount = config.camera("wrist")
    assert mount.mount == "flange" and (mount.width, mount.height) == (camera.width, camera.height)
    assert isinstance(real.gripper, RobotiqConfig)
    assert real.gripper.port.startswith("/dev/") and real.gripper.slave_id == 9
    assert real.gripper.baudrate == 115200 and real.gripper.max_width == config.gripper.max_width == 0.085


def test_calibration_workspace_bin_and_limits(config: RealCellConfig) -> None:
    real = config.real
    # A relative calibration path is read relative to the YAML itself.
    assert real.calibration_file == EXAMPLE.parent / "calibration" / "wrist.json"
    assert real.calibration_camera == "wrist" and real.require_calibration
    ws = config.workspace
    assert (ws.x_max - ws.x_min, ws.y_max - ws.y_min) == pytest.approx((0.448, 0.448))
    box = real.safety.box
    bin_x, bin_y, _ = config.bin_position
    assert box.x_min < ws.x_min < ws.x_max < box.x_max and box.x_min < bin_x < box.x_max
    assert box.y_min < ws.y_min < ws.y_max < box.y_max and box.y_min < bin_y < box.y_max
    # Commissioning speed: the planner stays within what the safety layer allows.
    assert config.motion.velocity_scale == real.safety.velocity_scale == 0.5


def test_every_line_is_documented_in_a_comment() -> None:
    for number, line in enumerate(EXAMPLE.read_text().splitlines(), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            assert "#" in line, f"{EXAMPLE.name} line {number} has no comment: {line!r}"


def test_its_simulated_twin_builds(config: RealCellConfig) -> None:
    cell = build_cell("sim", config)
    try:
        cell.connect()
        assert list(cell.cameras) == ["wrist"]
        assert np.allclose(cell.config.camera("wrist").T_mount_cam, config.camera("wrist").T_mount_cam)
    finally:
        cell.disconnect()


def test_doctor_fails_clearly_without_the_devices(capsys: pytest.CaptureFixture[str]) -> None:
    # No robot, camera or gripper here (and no vendor SDKs, no calibration file): every failure is one
    # line with its fix, exit status 1, no traceback.
    assert main(["doctor", "--cell", str(EXAMPLE)]) == 1
    out = capsys.readouterr().out
    assert "[FAIL]" in out and "fix:" in out
    assert "calibration" in out and "wrist.json" in out
    assert "Traceback" not in out


@pytest.mark.parametrize(
    "argv", [["pick-loop", "--backend", "real", "--agent", "heuristic"], ["calibrate", "--backend", "real"]]
)
def test_without_the_vendor_sdk_a_real_run_says_what_to_install(
    argv: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "flexivrdk", None)  # not importable, even where it is installed
    assert main([*argv, "--cell", str(EXAMPLE)]) == 2
    err = capsys.readouterr().err
    assert "--backend real" in err and "flexivrdk" in err and "pip install" in err
