"""The cell: one arm, one gripper, named cameras, a clock and the kinematic and motion models.

Backends build a :class:`Cell` (``hardware.pybullet.cell.build_sim_cell`` for simulation); everything
above the hardware layer (primitives, the pick loop, training) works on a Cell alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.config import CellConfig
from hardware.interfaces import Arm, Clock, Device, Gripper, RGBDCamera
from hardware.kinematics import RobotModel
from hardware.motion import MotionPlanner


@dataclass
class Cell(Device):
    """The devices and models of one robot cell, connected and disconnected as one device.

    Attributes:
        config: the configuration the cell was built from.
        arm: the robot arm.
        gripper: the parallel gripper on its flange.
        cameras: RGB-D cameras by configured name.
        clock: simulated or wall time.
        model: kinematics of the arm (the same URDF every backend uses).
        planner: joint and Cartesian trajectory generation under the configured limits.
    """

    config: CellConfig
    arm: Arm
    gripper: Gripper
    clock: Clock
    model: RobotModel
    planner: MotionPlanner
    cameras: dict[str, RGBDCamera] = field(default_factory=dict)

    @property
    def devices(self) -> list[Device]:
        """All devices, in connection order (arm first, so flange cameras find a live arm)."""
        return [self.arm, self.gripper, *self.cameras.values()]

    @property
    def is_connected(self) -> bool:
        """Whether every device is connected."""
        return all(device.is_connected for device in self.devices)

    def camera(self, name: str) -> RGBDCamera:
        """The camera called ``name``.

        Raises:
            KeyError: naming the cameras the cell has.
        """
        if name not in self.cameras:
            raise KeyError(f"no camera named {name!r} in this cell; it has {sorted(self.cameras)}")
        return self.cameras[name]

    def connect(self) -> None:
        """Connect every device; on a failure, disconnect the ones already connected and re-raise."""
        connected: list[Device] = []
        try:
            for device in self.devices:
                device.connect()
                connected.append(device)
        except BaseException:
            for device in reversed(connected):
                device.disconnect()
            raise

    def disconnect(self) -> None:
        """Disconnect every device in reverse order (idempotent)."""
        for device in reversed(self.devices):
            device.disconnect()
