"""Scene generators: seeded, split-respecting, and producing the arrangements they name."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from adqn.sim.arrangements import generate_scene_file, make_scene
from adqn.sim.scene import Scene, load_scene, settle
from hardware.config import Workspace
from hardware.pybullet.furniture import add_table, connect_direct


@pytest.fixture(scope="module")
def clutter() -> Scene:
    return make_scene("clutter", 10, seed=11)


def test_clutter_keeps_all_objects_in_the_workspace(clutter: Scene) -> None:
    assert len(clutter.objects) == 10
    workspace = Workspace()
    for obj in clutter.objects:
        assert workspace.contains(np.array(obj.position))
        assert obj.position[2] > 0.0
    assert clutter.seed == 11 and clutter.metadata["kind"] == "clutter"


def test_same_seed_same_scene_other_seed_other_scene(clutter: Scene) -> None:
    assert make_scene("clutter", 10, seed=11) == clutter
    assert make_scene("clutter", 3, seed=11).objects != make_scene("clutter", 3, seed=12).objects


@pytest.mark.parametrize("split", ["train", "test"])
def test_urdf_objects_come_from_their_split(split: str) -> None:
    scene = make_scene("clutter", 8, seed=1, split=split, library="urdf")  # type: ignore[arg-type]
    ids = [obj.spec.urdf_id for obj in scene.objects]
    assert len(ids) == 8 and scene.split == split
    assert all(i < 900 for i in ids) if split == "train" else all(i >= 900 for i in ids)


def test_adhesive_rows_leave_no_gap_for_a_finger() -> None:
    scene = make_scene("adhesive", 9, seed=3)
    client = connect_direct()
    try:
        add_table(client)
        bodies = load_scene(client, scene)
        boxes = [b for b, obj in zip(bodies, scene.objects, strict=True) if obj.spec.kind == "box"]
        touching = set()
        for a, b in itertools.combinations(boxes, 2):
            if p.getClosestPoints(a, b, 0.002, physicsClientId=client):
                touching |= {a, b}
    finally:
        p.disconnect(physicsClientId=client)
    assert len(boxes) >= 6
    assert len(touching) >= 6  # at least two rows of three, each box within 2 mm of its neighbour


def test_stacks_stay_stacked() -> None:
    scene = make_scene("stack", 8, seed=5)
    client = connect_direct()
    try:
        table = add_table(client)
        bodies = load_scene(client, scene)
        settle(client)
        elevated = [b for b in bodies if not p.getContactPoints(bodyA=b, bodyB=table, physicsClientId=client)]
        resting_on_objects = [b for b in elevated if p.getContactPoints(bodyA=b, physicsClientId=client)]
    finally:
        p.disconnect(physicsClientId=client)
    assert len(scene.objects) == 8
    assert len(resting_on_objects) >= 3  # 8 objects in stacks of 2-3: at least 3 sit on another


def test_generate_scene_file_writes_the_scene(tmp_path: Path) -> None:
    out = generate_scene_file(seed=4, objects=3, kind="clutter", split="test", out=tmp_path / "s.json")
    assert Scene.load(out) == make_scene("clutter", 3, seed=4, split="test")


def test_bad_requests_are_refused() -> None:
    with pytest.raises(ValueError, match="1 to 30"):
        make_scene("clutter", 0, seed=0)
    with pytest.raises(ValueError, match="clutter, adhesive or stack"):
        make_scene("pyramid", 3, seed=0)  # type: ignore[arg-type]
