"""Objects a user brings as files: URDFs and meshes by path, pinned by sha256, placed by centre of mass."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from adqn.eval.cases import CaseError, check_test_scene
from adqn.sim.objects import ObjectSpec, bottom_offset, spawn, spec_extents
from adqn.sim.scene import Scene, SceneError, capture_scene, load_scene, settle, validated
from hardware.pybullet.furniture import add_table, connect_direct


def write_box_urdf(
    path: Path,
    *,
    size: tuple[float, float, float] = (0.06, 0.04, 0.03),
    com: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mass: float = 0.2,
    friction: float | None = None,
    rgba: str = "0.9 0.1 0.1 1",
) -> Path:
    """A one-link URDF: a box collision, its inertial origin at ``com`` in the link frame."""
    sides = " ".join(map(str, size))
    contact = f'<contact><lateral_friction value="{friction}"/></contact>' if friction is not None else ""
    path.write_text(
        f"""<?xml version="1.0"?>
<robot name="{path.stem}"><link name="base">{contact}
  <inertial><origin xyz="{" ".join(map(str, com))}"/><mass value="{mass}"/>
    <inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
  <visual><geometry><box size="{sides}"/></geometry><material name="m"><color rgba="{rgba}"/></material>
  </visual>
  <collision><geometry><box size="{sides}"/></geometry></collision>
</link></robot>
"""
    )
    return path


def write_mesh_urdf(folder: Path) -> Path:
    """A URDF whose collision mesh is ``meshes/shell.obj`` (not ``<stem>.obj``), half-scaled in the file."""
    (folder / "meshes").mkdir()
    corners = [(x, y, z) for x in (-0.05, 0.05) for y in (-0.03, 0.03) for z in (-0.02, 0.02)]
    faces = ["1 2 4 3", "5 7 8 6", "1 5 6 2", "3 4 8 7", "1 3 7 5", "2 6 8 4"]
    lines = [f"v {x} {y} {z}" for x, y, z in corners] + [f"f {face}" for face in faces]
    (folder / "meshes" / "shell.obj").write_text("\n".join(lines) + "\n")
    mesh = '<mesh filename="meshes/shell.obj" scale="0.5 0.5 0.5"/>'
    path = folder / "widget.urdf"
    path.write_text(
        f"""<?xml version="1.0"?>
<robot name="widget"><link name="base">
  <inertial><origin xyz="0 0 0"/><mass value="0.05"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  <visual><geometry>{mesh}</geometry></visual>
  <collision><geometry>{mesh}</geometry></collision>
</link></robot>
"""
    )
    return path


def scene_with(spec: dict[str, object], position: tuple[float, float, float], split: str = "test") -> dict:
    """A one-object scene as plain data."""
    return {
        "name": "user",
        "split": split,
        "objects": [{"spec": spec, "position": position, "quat_xyzw": [0, 0, 0, 1]}],
    }


def test_offset_inertial_origin_stays_at_its_stored_pose(client: int, tmp_path: Path) -> None:
    """The stored pose is the centre of mass: the box rests where the scene puts it, not 23 mm off."""
    write_box_urdf(tmp_path / "offset.urdf", com=(0.02, 0.01, -0.005))
    stored = (0.55, 0.02, 0.015 - 0.005 + 1e-4)  # the box's bottom 0.1 mm above the table
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene_with({"urdf": "offset.urdf"}, stored)))
    scene = Scene.load(scene_file)
    (body,) = load_scene(client, scene)
    start = p.getBasePositionAndOrientation(body, physicsClientId=client)[0]
    assert np.allclose(start, stored, atol=1e-9)
    settle(client, 240)  # 1 s
    position = p.getBasePositionAndOrientation(body, physicsClientId=client)[0]
    assert np.linalg.norm(np.subtract(position, stored)) < 0.005
    assert bottom_offset(scene.objects[0].spec) == pytest.approx(0.010, abs=1e-6)


def test_box_and_differently_named_mesh_urdfs_are_sized_by_their_collision(tmp_path: Path) -> None:
    box = ObjectSpec.model_validate({"urdf": str(write_box_urdf(tmp_path / "block.urdf")), "scale": 0.8})
    mesh = ObjectSpec.model_validate({"urdf": str(write_mesh_urdf(tmp_path))})
    assert np.allclose(spec_extents(box), np.array([0.06, 0.04, 0.03]) * 0.8, atol=1e-6)
    assert np.allclose(spec_extents(mesh), [0.05, 0.03, 0.02], atol=1e-6)
    for spec in (box, mesh):
        scene = Scene.model_validate(scene_with(spec.model_dump(), (0.55, 0.0, 0.05)))
        check_test_scene(scene, origin="user")  # the gripper check reads these sizes
    wide = ObjectSpec.model_validate(
        {"urdf": str(write_box_urdf(tmp_path / "plate.urdf", size=(0.2, 0.12, 0.01)))}
    )
    with pytest.raises(CaseError, match="120 mm wide in every pose"):
        check_test_scene(
            Scene.model_validate(scene_with(wide.model_dump(), (0.55, 0.0, 0.05))), origin="user"
        )


def test_a_changed_object_file_is_refused_by_its_hash(tmp_path: Path) -> None:
    parts = tmp_path / "parts"
    parts.mkdir()
    write_mesh_urdf(parts)
    scene = Scene.model_validate(scene_with({"urdf": str(parts / "widget.urdf")}, (0.55, 0.0, 0.05)))
    saved = scene.save(tmp_path / "scene.json")
    written = json.loads(saved.read_text())["objects"][0]["spec"]
    assert written["file"] == "parts/widget.urdf" and len(written["sha256"]) == 64  # relative, pinned
    assert Scene.load(saved) == scene
    mesh = parts / "meshes" / "shell.obj"  # a mesh the URDF names counts as part of the object
    mesh.write_text(mesh.read_text().replace("0.05", "0.07"))
    with pytest.raises(SceneError, match=r"has changed since the scene was made.*restore the original file"):
        Scene.load(saved)


def test_urdf_mass_friction_and_colour_survive_unless_overridden(client: int, tmp_path: Path) -> None:
    path = write_box_urdf(tmp_path / "rubber.urdf", mass=0.2, friction=0.35, rgba="0.1 0.2 0.9 1")
    own = ObjectSpec.model_validate({"urdf": str(path)})
    body = spawn(client, own, (0.55, 0.0, 0.02), (0, 0, 0, 1))
    mass, friction = p.getDynamicsInfo(body, -1, physicsClientId=client)[:2]
    assert (mass, friction) == (pytest.approx(0.2), pytest.approx(0.35))
    assert p.getVisualShapeData(body, physicsClientId=client)[0][7] == pytest.approx((0.1, 0.2, 0.9, 1.0))
    over = ObjectSpec.model_validate(
        {"urdf": str(path), "mass": 0.05, "lateral_friction": 1.1, "rgba": [1, 1, 0, 1]}
    )
    body = spawn(client, over, (0.65, 0.0, 0.02), (0, 0, 0, 1))
    mass, friction = p.getDynamicsInfo(body, -1, physicsClientId=client)[:2]
    assert (mass, friction) == (pytest.approx(0.05), pytest.approx(1.1))
    assert p.getVisualShapeData(body, physicsClientId=client)[0][7] == pytest.approx((1.0, 1.0, 0.0, 1.0))


def test_a_mesh_file_object_loads_and_rests(client: int, tmp_path: Path) -> None:
    write_mesh_urdf(tmp_path)
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(
        json.dumps(scene_with({"mesh": "meshes/shell.obj", "scale": 0.5}, (0.55, 0.0, 0.0101)))
    )
    scene = Scene.load(scene_file)
    assert np.allclose(spec_extents(scene.objects[0].spec), [0.05, 0.03, 0.02])
    (body,) = load_scene(client, scene)
    settle(client, 240)
    position = p.getBasePositionAndOrientation(body, physicsClientId=client)[0]
    assert np.linalg.norm(np.subtract(position, (0.55, 0.0, 0.01))) < 0.003


def test_bad_object_files_are_refused_with_the_fix(tmp_path: Path) -> None:
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(scene_with({"urdf": "missing.urdf"}, (0.55, 0.0, 0.05))))
    with pytest.raises(
        SceneError, match=r"object file not found: .*missing.urdf \(relative to .*fix the path"
    ):
        Scene.load(scene_file)
    write_mesh_urdf(tmp_path)
    with pytest.raises(SceneError, match="cannot come from file"):
        validated(scene_with({"mesh": str(tmp_path / "widget.urdf")}, (0.55, 0.0, 0.05)))
    with pytest.raises(SceneError, match="not both"):
        validated(scene_with({"urdf": "widget.urdf", "kind": "urdf"}, (0.55, 0.0, 0.05)))


def test_a_pybullet_model_with_an_offset_centre_of_mass_reloads_where_it_rested(tmp_path: Path) -> None:
    """PyBullet's teddy (centre of mass 91 mm off its link origin at scale 1) reloads where it rested."""
    teddy = ObjectSpec.model_validate(
        {"urdf": str(Path(pybullet_data.getDataPath()) / "teddy_vhacd.urdf"), "scale": 0.7}
    )
    scene = Scene.model_validate(scene_with(teddy.model_dump(), (0.55, 0.0, 0.06)))
    client_id = connect_direct()
    try:
        add_table(client_id)
        bodies = load_scene(client_id, scene)
        settle(client_id)
        rested = capture_scene(client_id, bodies, scene)
    finally:
        p.disconnect(physicsClientId=client_id)
    path = rested.save(tmp_path / "teddy.json")
    client_id = connect_direct()
    try:
        add_table(client_id)
        (body,) = load_scene(client_id, Scene.load(path))
        start = p.getBasePositionAndOrientation(body, physicsClientId=client_id)[0]
        settle(client_id, 240)
        position = p.getBasePositionAndOrientation(body, physicsClientId=client_id)[0]
    finally:
        p.disconnect(physicsClientId=client_id)
    assert np.allclose(start, rested.objects[0].position, atol=1e-9)  # not 64 mm off, as loadURDF puts it
    assert np.linalg.norm(np.subtract(position, rested.objects[0].position)) < 0.005
