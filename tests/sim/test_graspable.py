"""The privileged grasp check agrees with real grasps executed by the simulated cell."""

from __future__ import annotations

from adqn.actions import Primitive, make_action
from adqn.sim.env import SimEnv
from adqn.sim.graspable import GraspFit, best_fits, graspable_objects
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from adqn.sim.tray import Tray

BOX = ObjectSpec(kind="box", dimensions=(0.045, 0.045, 0.04), mass=0.08)


def _scene(centres: list[tuple[float, float]], *, tray: Tray | None = None) -> Scene:
    objects = [SceneObject(spec=BOX, position=(x, y, 0.0201), quat_xyzw=(0, 0, 0, 1)) for x, y in centres]
    return Scene(split="test", objects=tuple(objects), tray=tray)


def _fits(env: SimEnv) -> list[GraspFit]:
    obstacles = [] if env.tray is None else [env.tray]
    return best_fits(env.client, env.objects, obstacles=obstacles)


def _grasp(env: SimEnv, fit: GraspFit) -> bool:
    row, col = env.spec.base_to_pixel(float(fit.position[0]), float(fit.position[1]))
    action = make_action(
        Primitive.GRASP,
        row=row,
        col=col,
        rotation=fit.rotation,
        surface_height=fit.surface_height,
        spec=env.spec,
    )
    return env.step(action).success


def test_a_free_object_is_graspable_and_its_grasp_succeeds(env: SimEnv) -> None:
    env.reset(scene=_scene([(0.58, 0.0)], tray=Tray()))
    fits = graspable_objects(env.client, env.objects, obstacles=[env.tray] if env.tray else [])
    assert len(fits) == 1
    assert _grasp(env, fits[0])


def test_a_boxed_in_object_is_not_graspable_and_its_grasp_fails(env: SimEnv) -> None:
    side = BOX.dimensions[0]
    middle = (0.58, 0.0)
    ring = [(middle[0] + dx * side, middle[1] + dy * side) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
    env.reset(scene=_scene([middle, *[c for c in ring if c != middle]]))
    fits = _fits(env)
    assert not fits[0].feasible  # the middle one, at every yaw
    assert env.objects_left == 9
    assert not _grasp(env, fits[0])


def test_an_object_flush_in_a_tray_corner_is_not_graspable(env: SimEnv) -> None:
    tray = Tray()
    inside_x = env.cell_config.workspace.x_min + tray.clearance + tray.wall_thickness
    inside_y = env.cell_config.workspace.y_min + tray.clearance + tray.wall_thickness
    half = BOX.dimensions[0] / 2
    env.reset(scene=_scene([(inside_x + half + 0.0005, inside_y + half + 0.0005)], tray=tray))
    assert not _fits(env)[0].feasible
    env.reset(scene=_scene([(inside_x + half + 0.0005, inside_y + half + 0.0005)]))  # no walls
    assert _fits(env)[0].feasible
