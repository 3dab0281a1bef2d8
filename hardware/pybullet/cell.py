"""Build a complete simulated cell: world, arm, gripper, cameras, clock, kinematics and motion."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import TracebackType

from hardware.cell import Cell
from hardware.config import CellConfig
from hardware.interfaces import RGBDCamera
from hardware.kinematics import DEFAULT_URDF, RobotModel
from hardware.motion import MotionPlanner
from hardware.pybullet.arm import SimArm
from hardware.pybullet.camera import SimCamera
from hardware.pybullet.gripper import JawCommand, SimGripper
from hardware.pybullet.world import SimClock, SimWorld


@dataclass(frozen=True)
class SimSnapshot:
    """A saved physics state plus the standing jaw command, which PyBullet does not save."""

    state_id: int
    jaws: JawCommand


@dataclass
class SimCell(Cell):
    """A :class:`Cell` whose devices live in a :class:`SimWorld`, with the handles a simulation needs.

    Attributes:
        world: the physics client, table, bin and step counter.
    """

    world: SimWorld = field(kw_only=True)

    @property
    def sim_arm(self) -> SimArm:
        """The arm as its simulated type (body id, link ids, tracking report, reset).

        A safety wrapper (``hardware.safety.SafeArm``) keeps the simulated arm as ``inner``.
        """
        arm = getattr(self.arm, "inner", self.arm)
        if not isinstance(arm, SimArm):
            raise TypeError(f"this cell's arm is a {type(arm).__name__}, not a simulated arm")
        return arm

    @property
    def sim_gripper(self) -> SimGripper:
        """The gripper as its simulated type (finger contacts, reset)."""
        assert isinstance(self.gripper, SimGripper)
        return self.gripper

    @property
    def arm_body(self) -> int:
        """PyBullet body id of the robot (arm and gripper)."""
        return self.sim_arm.body

    @property
    def finger_links(self) -> list[int]:
        """PyBullet link indices of the (left, right) fingers on :attr:`arm_body`."""
        return list(self.sim_gripper.finger_links)

    def reset_robot(self) -> None:
        """Teleport the arm to its home posture with the jaws open (no time passes)."""
        self.sim_arm.reset(self.config.home_joints)
        self.sim_gripper.reset(self.config.gripper.max_width)

    def save_state(self) -> SimSnapshot:
        """Snapshot the physics state (bodies must stay the same until it is restored)."""
        return SimSnapshot(state_id=self.world.save_state(), jaws=self.sim_gripper.command)

    def restore_state(self, snapshot: SimSnapshot) -> None:
        """Return to a snapshot and re-aim the servos at the restored posture and jaw command.

        PyBullet restores positions and velocities but not motor targets, so without this the arm
        would spring back toward where it was commanded before the restore.
        """
        self.world.restore_state(snapshot.state_id)
        self.sim_arm.stop()
        self.sim_gripper.restore_command(snapshot.jaws)

    def remove_state(self, snapshot: SimSnapshot) -> None:
        """Free a snapshot's memory."""
        self.world.remove_state(snapshot.state_id)

    def close(self) -> None:
        """Disconnect every device and close the physics client (idempotent)."""
        self.disconnect()
        self.world.close()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def build_sim_cell(config: CellConfig, *, seed: int = 0, gui: bool = False) -> SimCell:
    """A simulated cell from a cell configuration, not yet connected.

    The arm starts at ``config.home_joints`` with the jaws open. Camera ``i`` draws its depth noise
    from seed ``seed + i``.

    Args:
        config: the cell to simulate.
        seed: base seed of the cameras' noise generators.
        gui: open the PyBullet GUI instead of a headless client.
    """
    world = SimWorld(config, gui=gui)
    model = RobotModel(DEFAULT_URDF, tcp_offset=config.tcp_offset)
    arm = SimArm(world, model, home_joints=config.home_joints, urdf_path=DEFAULT_URDF)
    gripper = SimGripper(arm, config.gripper)
    gripper.reset(config.gripper.max_width)
    clock = SimClock(world)
    cameras: dict[str, RGBDCamera] = {
        mount.name: SimCamera(world, mount, clock=clock, flange_pose=arm.flange_pose, seed=seed + i)
        for i, mount in enumerate(config.cameras)
    }
    return SimCell(
        config=config,
        arm=arm,
        gripper=gripper,
        clock=clock,
        model=model,
        planner=MotionPlanner(model, config.motion),
        cameras=cameras,
        world=world,
    )
