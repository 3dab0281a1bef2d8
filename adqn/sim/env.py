"""The grasping task on the simulated cell: scenes in, observations out, primitives judged.

World (the SimCell: physics, robot, cameras, motion) and task (scene, success, facts) stay apart: the
cell knows nothing of objects; this module loads scenes into it, observes through the same perception as
a real cell, runs the same primitives, and judges them with privileged simulator facts (which object is
held, where objects went). Training, evaluation and the simulated pick loop all step this environment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.execution import Refusal, execute_plan, plan_action
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps, make_heightmaps
from adqn.perception.leveling import ViewLeveling, level_frames
from adqn.sim.arrangements import make_scene
from adqn.sim.facts import held_object
from adqn.sim.graspable import graspable_objects
from adqn.sim.packed import make_packed_scene
from adqn.sim.perturb import Perturbation, ViewErrors, perturb_cell
from adqn.sim.scene import Scene, load_scene
from adqn.sim.tray import spawn_tray
from hardware.config import CellConfig
from hardware.errors import NOT_EXECUTABLE
from hardware.primitives import Phase, place_in_bin
from hardware.pybullet.cell import SimCell, build_sim_cell
from hardware.types import RGBDFrame

SETTLE_STEPS = 240  # 1 s: objects come to rest after loading or after an action
MOVED = 0.01  # m: an object displaced more than this means the scene changed
LIFTED = 0.05  # m: a held object must have risen this much for a grasp to count


@dataclass(frozen=True)
class StepResult:
    """What one primitive did, judged with simulator facts.

    Attributes:
        success: grasp: an object rose between both pads; shift: the scene changed.
        dx: after a shift, the distance from the fingertips to the nearest object centre (paper Eq. 5).
        picked: body id of the picked object.
        objects_left: objects still in the workspace.
        objects_lost: objects that left the workspace this step (pushed off, dropped outside the bin).
        sim_time: simulated seconds the primitive took (motion, gripper, return to rest).
        phases: the timed phases.
        error: why the action could not be executed (nothing moved), if so.
    """

    primitive: Primitive
    success: bool
    scene_changed: bool
    dx: float | None
    picked: int | None
    objects_left: int
    objects_lost: int
    sim_time: float
    phases: tuple[Phase, ...] = ()
    error: str | None = None


@dataclass
class SimEnv:
    """The simulated cell plus a scene of objects.

    Args:
        cell_config: the simulated cell.
        spec: heightmap grid of the observations.
        cameras: which configured cameras observe (the paper's two fixed ones by default).
        split: object split used for generated scenes ("train" or "test").
        seed: seed of the cameras' noise.
        carry_to_bin: carry picked objects to the bin (evaluation, pick loop) instead of removing them
            once lifted (training: same outcome, less simulated motion).
        perturbation: a cell that differs from what it believes (:mod:`adqn.sim.perturb`), drawn from
            ``seed``; None: the cell as configured.
        randomise: domain randomisation: every reset draws a fresh perturbation up to these levels.
        level_table: level each view on its table before fusion (:mod:`adqn.perception.leveling`): the
            frames :meth:`capture` returns carry the corrected poses; off: the believed ones.
    """

    cell_config: CellConfig
    spec: HeightmapSpec
    cameras: tuple[str, ...] = ("overhead", "oblique")
    split: str = "train"
    seed: int = 0
    carry_to_bin: bool = False
    perturbation: Perturbation | None = None
    randomise: Perturbation | None = None
    level_table: bool = False
    cell: SimCell = field(init=False)
    objects: list[int] = field(init=False, default_factory=list)
    scene: Scene | None = field(init=False, default=None)
    tray: int | None = field(init=False, default=None)
    view_errors: dict[str, ViewErrors] = field(init=False, default_factory=dict)
    last_frames: list[RGBDFrame] = field(init=False, default_factory=list)  # of the last observe()
    last_leveling: list[ViewLeveling] = field(init=False, default_factory=list)  # of the last capture()

    def __post_init__(self) -> None:
        for name in self.cameras:
            self.cell_config.camera(name)  # unknown camera names fail here, before the world is built
        self.cell = build_sim_cell(self.cell_config, seed=self.seed)
        self.cell.connect()
        if self.perturbation is not None and not self.perturbation.is_neutral:
            self.view_errors = perturb_cell(
                self.cell, self.perturbation, cameras=self.cameras, seed=self.seed
            )
        self._rest()

    @property
    def client(self) -> int:
        """PyBullet client id of the cell."""
        return self.cell.world.client

    @property
    def objects_left(self) -> int:
        """Objects whose centre lies in the workspace."""
        return len(self.objects)

    def close(self) -> None:
        """Close the physics client."""
        self.cell.close()

    # -- scenes ---------------------------------------------------------------------------------
    def reset(
        self, *, kind: str = "clutter", objects: int = 10, seed: int = 0, scene: Scene | None = None
    ) -> None:
        """Clear the table and load ``scene``, or a freshly generated one of ``kind`` (clutter, adhesive,
        stack, packed: a tray scene, whose object count is its own, or families: clutter of the
        procedural shape families of :mod:`adqn.sim.families`)."""
        if scene is None and kind == "packed":
            # A walled tray of 5-9 blocks flush against each other and the walls (adqn.sim.packed).
            scene = make_packed_scene(seed, self.split, self.cell_config.workspace)  # type: ignore[arg-type]
        if scene is None and kind == "families":
            workspace = self.cell_config.workspace
            scene = make_scene("clutter", objects, seed, self.split, workspace, library="families")  # type: ignore[arg-type]
        if scene is None:
            scene = make_scene(kind, objects, seed, self.split, self.cell_config.workspace)  # type: ignore[arg-type]
        for body in self.objects:
            p.removeBody(body, physicsClientId=self.client)
        self.objects = []
        if self.tray is not None:
            p.removeBody(self.tray, physicsClientId=self.client)
            self.tray = None
        self.cell.reset_robot()
        self._rest(teleport=True)
        if self.randomise is not None:
            drawn = self.randomise.sample(np.random.default_rng([self.seed, seed]))
            self.view_errors = perturb_cell(self.cell, drawn, cameras=self.cameras, seed=self.seed + seed)
        if scene.tray is not None:
            self.tray = spawn_tray(self.client, scene.tray, scene.workspace, table_height=scene.table_height)
        self.objects = load_scene(self.client, scene)
        self.scene = scene
        self.cell.world.step(SETTLE_STEPS)
        self._drop_lost()

    def graspable_count(self) -> int:
        """How many objects admit a collision-free top-down grasp now (privileged sim geometry).

        For shaping training rewards only: a policy never sees it.
        """
        obstacles = [] if self.tray is None else [self.tray]
        table = self.scene.table_height if self.scene is not None else 0.0
        return len(graspable_objects(self.client, self.objects, obstacles=obstacles, table_height=table))

    # -- observation ----------------------------------------------------------------------------
    def capture(self) -> list[RGBDFrame]:
        """One frame from each observing camera, as a perturbed cell would deliver it if it is one, leveled
        on the table with :attr:`level_table` (what was done per view in :attr:`last_leveling`)."""
        frames = [self.cell.cameras[name].capture() for name in self.cameras]
        frames = [self.view_errors[f.camera].apply(f) if f.camera in self.view_errors else f for f in frames]
        leveled = level_frames(frames, self.spec, on=self.level_table)
        self.last_leveling = leveled.views
        return leveled.frames

    def observe(self) -> Heightmaps:
        """Heightmaps fused from the observing cameras (the arm is parked out of view); the frames stay
        in :attr:`last_frames`."""
        self.last_frames = self.capture()
        return make_heightmaps(self.last_frames, self.spec)

    # -- acting ---------------------------------------------------------------------------------
    def step(self, action: Action) -> StepResult:
        """Plan and execute a shift or grasp (:mod:`adqn.execution`), judge it, park the arm out of view."""
        before = self._positions()
        t0 = self.cell.clock.now()
        phases, picked, dx, error = self._act(action)
        try:
            phases += self._rest()
        except NOT_EXECUTABLE as err:
            # The action left the arm where no motion can start from (contact pushed a joint past its
            # soft limit): put it back at rest, as an operator would recover a real cell, and say so.
            self._rest(teleport=True)
            error = f"{error}; " if error else ""
            error += f"the arm could not return to rest and was reset there: {err}"
        self.cell.world.step(SETTLE_STEPS // 4)
        lost = self._drop_lost()
        changed = _scene_changed(before, self._positions())
        return StepResult(
            primitive=action.primitive,
            success=picked is not None if action.primitive is Primitive.GRASP else changed,
            scene_changed=changed,
            dx=dx,
            picked=picked,
            objects_left=self.objects_left,
            objects_lost=lost,
            sim_time=self.cell.clock.now() - t0,
            phases=tuple(phases),
            error=error,
        )

    def _act(self, action: Action) -> tuple[list[Phase], int | None, float | None, str | None]:
        """Run the action's plan: its phases, the picked object, a shift's dx, or why it was refused.

        Training explores: no controller checks, the arm tries whatever the motion planner can plan.
        """
        heights = {body: self._position(body)[2] for body in self.objects}
        plan = plan_action(self.cell, action, check=False)
        if isinstance(plan, Refusal):
            return [], None, None, plan.reason
        run = execute_plan(self.cell, plan)
        if run.refusal is not None:
            return [], None, None, run.refusal.reason
        if action.primitive is Primitive.SHIFT:
            return list(run.phases), None, self._nearest_object_distance(action.end_position), None
        picked, phases = self._after_grasp(heights)
        return [*run.phases, *phases], picked, None, None

    def _after_grasp(self, heights: dict[int, float]) -> tuple[int | None, list[Phase]]:
        """Judge a finished grasp with simulator facts; carry a held object to the bin or remove it."""
        held = self._held_object(heights)
        if held is None:
            return None, [Phase("release", self.cell.gripper.open())]
        phases: list[Phase] = []
        if self.carry_to_bin:
            phases += place_in_bin(self.cell).phases
            self.cell.world.step(SETTLE_STEPS // 2)
            if not self.cell.world.bin.contains_xy(self._position(held)):
                return None, phases  # dropped on the way: counted as lost by the caller
        else:
            phases.append(Phase("release", self.cell.gripper.open()))
        p.removeBody(held, physicsClientId=self.client)
        self.objects.remove(held)
        return held, phases

    def _held_object(self, heights_before: dict[int, float]) -> int | None:
        """The object held between both pads, if it rose with the lift (the gripper facts' success)."""
        left, right = self.cell.finger_links
        held = held_object(
            self.client, gripper_id=self.cell.arm_body, finger_links=(left, right), object_ids=self.objects
        )
        if held is None or self._position(held)[2] < heights_before[held] + LIFTED:
            return None
        return held

    # -- facts ----------------------------------------------------------------------------------
    def _position(self, body: int) -> NDArray[np.float64]:
        pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return np.asarray(pos, dtype=np.float64)

    def _positions(self) -> dict[int, NDArray[np.float64]]:
        return {body: self._position(body) for body in self.objects}

    def _nearest_object_distance(self, point: NDArray[np.float64]) -> float | None:
        if not self.objects:
            return None
        return float(min(np.linalg.norm(self._position(b) - point) for b in self.objects))

    def _drop_lost(self) -> int:
        """Remove objects that left the workspace (off the footprint or below the table)."""
        ws = self.cell_config.workspace
        lost = [
            b
            for b in self.objects
            if not ws.contains(self._position(b))
            or self._position(b)[2] < self.cell_config.table_height - 0.05
        ]
        for body in lost:
            p.removeBody(body, physicsClientId=self.client)
            self.objects.remove(body)
        return len(lost)

    def _rest(self, *, teleport: bool = False) -> tuple[Phase, ...]:
        """Park the arm out of the fixed cameras' view."""
        q_rest = np.asarray(self.cell_config.rest_joints)
        if teleport:
            self.cell.sim_arm.reset(q_rest)
            return ()
        trajectory = self.cell.planner.move_joints(self.cell.arm.joint_positions(), q_rest)
        self.cell.arm.execute(trajectory)
        return (Phase("rest", trajectory.duration),)


def _scene_changed(before: dict[int, NDArray[np.float64]], after: dict[int, NDArray[np.float64]]) -> bool:
    if set(before) != set(after):
        return True
    return any(np.linalg.norm(after[b] - before[b]) > MOVED for b in before)
