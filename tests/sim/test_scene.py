"""Scenes: exact JSON round trips, faithful reloading, and bad input refused before anything spawns."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
import pytest

from adqn.sim.objects import ObjectSpec, spawn, urdf_spec, vpg_block
from adqn.sim.scene import Scene, SceneError, SceneObject, capture_scene, load_scene, settle
from hardware.config import CellConfig
from hardware.pybullet.furniture import add_bin, add_table, connect_direct

SPECS = [
    ObjectSpec(kind="box", dimensions=(0.05, 0.04, 0.03)),
    ObjectSpec(kind="cylinder", dimensions=(0.02, 0.06)),
    ObjectSpec(kind="prism", dimensions=(0.05, 0.04, 0.04)),
    ObjectSpec(kind="arch", dimensions=(0.08, 0.04, 0.05)),
    ObjectSpec(kind="mesh", source=vpg_block("1")),
    urdf_spec(5, split="train"),
]


def _dropped_scene(client: int) -> tuple[list[int], Scene]:
    """Drop one object of each kind in a row (the box on top of the arch), settle, capture."""
    spots = [(0.42, -0.12), (0.56, -0.12), (0.70, -0.12), (0.45, 0.08), (0.62, 0.08), (0.75, 0.1)]
    bodies = [spawn(client, s, (x, y, 0.06), (0, 0, 0, 1)) for s, (x, y) in zip(SPECS, spots, strict=True)]
    bodies.append(spawn(client, SPECS[0], (0.45, 0.08, 0.12), (0.0, 0.0, 0.38, 0.925)))
    settle(client)
    placeholder = [SceneObject(spec=s, position=(0.5, 0.0, 0.1), quat_xyzw=(0, 0, 0, 1)) for s in SPECS]
    placeholder.append(placeholder[0])
    return bodies, capture_scene(client, bodies, Scene(name="kinds", seed=1, objects=tuple(placeholder)))


def test_json_round_trip_is_exact(client: int, tmp_path: Path) -> None:
    _, scene = _dropped_scene(client)
    path = scene.save(tmp_path / "nested" / "scene.json")
    assert Scene.load(path) == scene
    assert Scene.load(path).objects[0].position == scene.objects[0].position  # floats bit for bit


def test_reloaded_scene_rests_where_it_was_captured(client: int, tmp_path: Path) -> None:
    bodies, scene = _dropped_scene(client)
    assert scene.objects[-1].position[2] > 0.06  # the last box came to rest on the arch
    fresh = connect_direct()
    try:
        add_table(fresh)
        reloaded = load_scene(fresh, Scene.load(scene.save(tmp_path / "scene.json")))
        settle(fresh)
        for body, obj in zip(reloaded, scene.objects, strict=True):
            position, quat = p.getBasePositionAndOrientation(body, physicsClientId=fresh)
            assert np.linalg.norm(np.subtract(position, obj.position)) < 1e-3
            assert abs(float(np.dot(quat, obj.quat_xyzw))) > math.cos(0.01 / 2)  # within 0.01 rad
    finally:
        p.disconnect(physicsClientId=fresh)
    assert len(bodies) == len(reloaded)


def _valid_data() -> dict[str, Any]:
    box = {"spec": {"kind": "box", "dimensions": [0.04, 0.04, 0.04]}, "position": [0.5, 0.0, 0.02]}
    mesh = {"spec": {"kind": "mesh", "source": "vpg_blocks/4.obj"}, "position": [0.6, 0.1, 0.025]}
    for obj in (box, mesh):
        obj["quat_xyzw"] = [0.0, 0.0, 0.0, 1.0]
    return {"name": "two", "objects": [box, mesh]}


BAD_EDITS = {
    "missing mesh": (("objects", 1, "spec", "source"), "vpg_blocks/5.obj", "vpg_blocks/5.obj"),
    "negative scale": (("objects", 1, "spec", "scale"), -0.5, "objects[1].spec.scale"),
    "zero scale": (("objects", 0, "spec", "scale"), 0.0, "objects[0].spec.scale"),
    "outside the table": (("objects", 1, "position"), [1.5, 0.1, 0.025], "outside the table"),
    "below the table": (("objects", 0, "position"), [0.5, 0.0, -0.05], "below the table"),
    "NaN position": (("objects", 0, "position"), [float("nan"), 0.0, 0.02], "finite"),
    "unknown kind": (("objects", 0, "spec", "kind"), "torus", "objects[0].spec.kind"),
    "test object in train": (("objects", 1, "spec"), {"kind": "urdf", "source": "950"}, "test object"),
    "unknown field": (("objects", 0, "colour"), "red", "objects[0].colour"),
}


@pytest.mark.parametrize("problem", sorted(BAD_EDITS))
def test_bad_scene_raises_and_spawns_nothing(client: int, tmp_path: Path, problem: str) -> None:
    (*where, key), value, expected = BAD_EDITS[problem]
    data = _valid_data()
    target: Any = data
    for step in where:
        target = target[step]
    target[key] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    before = p.getNumBodies(physicsClientId=client)
    with pytest.raises(SceneError, match=expected.replace("[", r"\[").replace("]", r"\]")):
        load_scene(client, Scene.load(path))
    assert p.getNumBodies(physicsClientId=client) == before


def test_malformed_json_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text('{\n  "name": "x",\n  "objects": [\n    {"spec": }\n  ]\n}\n')
    with pytest.raises(SceneError, match="line 4, column 14"):
        Scene.load(path)


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match=r"absent\.json"):
        Scene.load(tmp_path / "absent.json")


def test_load_scene_revalidates_unchecked_scenes(client: int) -> None:
    """A scene built without validation (model_construct) is still checked before spawning."""
    good = Scene.model_validate(_valid_data())
    outside = good.objects[1].model_copy(update={"position": (0.2, 0.5, 0.03)})  # model_copy skips checks
    scene = good.model_copy(update={"objects": (good.objects[0], outside)})
    before = p.getNumBodies(physicsClientId=client)
    with pytest.raises(SceneError, match=r"object 1 \(mesh vpg_blocks/4.obj\) .* outside the table"):
        load_scene(client, scene)
    assert p.getNumBodies(physicsClientId=client) == before


def test_table_and_bin_hold_objects() -> None:
    config = CellConfig()
    client = connect_direct()
    try:
        add_table(client, height=0.1)
        add_bin(client, (config.bin_position[0], config.bin_position[1], 0.1), config.bin_size)
        on_table = spawn(client, SPECS[0], (0.5, 0.0, 0.2), (0, 0, 0, 1))
        in_bin = spawn(client, SPECS[0], (config.bin_position[0], config.bin_position[1], 0.3), (0, 0, 0, 1))
        settle(client)
        table_z = p.getBasePositionAndOrientation(on_table, physicsClientId=client)[0][2]
        bin_pos = p.getBasePositionAndOrientation(in_bin, physicsClientId=client)[0]
    finally:
        p.disconnect(physicsClientId=client)
    assert table_z == pytest.approx(0.1 + 0.015, abs=1e-3)  # a 30 mm box on a table top at 0.1 m
    assert bin_pos[2] == pytest.approx(0.1 + 0.01 + 0.015, abs=1e-3)  # on the bin's 10 mm floor
    assert bin_pos[:2] == pytest.approx(config.bin_position[:2], abs=5e-3)
