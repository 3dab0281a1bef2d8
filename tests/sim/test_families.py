"""Shape families: unseen ranges outside training ranges, every family spawns and settles in the
workspace with dimensions inside its split's ranges, scenes of families are seeded, and training draws
them only when asked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from adqn.cli.main import main
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import OBJECT_HEIGHT
from adqn.rl.collect import SCENE_KINDS, scene_weights
from adqn.rl.config import EpisodeConfig, TrainConfig
from adqn.sim.arrangements import make_scene
from adqn.sim.env import SimEnv
from adqn.sim.families import FAMILIES, UPRIGHT, ShapeFamily, family_of
from adqn.sim.objects import ObjectSpec, Split, bottom_offset, spawn, spec_extents
from adqn.sim.scene import Scene, settle
from hardware.config import CellConfig, Workspace
from hardware.transforms import quat_to_matrix

SPLITS: tuple[Split, ...] = ("train", "test")
GRIPPER_OPENING = 0.085


def _ids(family: ShapeFamily) -> str:
    return family.name


@pytest.mark.parametrize("family", FAMILIES, ids=_ids)
def test_unseen_ranges_lie_outside_the_training_ranges_in_every_dimension(family: ShapeFamily) -> None:
    assert len(family.train) == len(family.unseen) == len(family.parameters)
    for name, (low, high), (u_low, u_high) in zip(
        family.parameters, family.train, family.unseen, strict=True
    ):
        assert 0 < low < high and 0 < u_low < u_high, name
        assert u_high < low or u_low > high, f"{family.name}.{name}: {u_low}-{u_high} overlaps {low}-{high}"


def test_family_names_are_unique_and_the_kinds_are_the_ones_asked_for() -> None:
    assert len({f.name for f in FAMILIES}) == len(FAMILIES)
    kinds = {f.kind for f in FAMILIES}
    assert {"box", "sphere", "cylinder", "cup"} <= kinds


@pytest.mark.parametrize("split", SPLITS)
def test_drawn_objects_are_recognised_as_their_family_and_only_in_their_split(split: Split) -> None:
    rng = np.random.default_rng(5)
    other: Split = "test" if split == "train" else "train"
    for family in FAMILIES:
        for _ in range(20):
            drawn = family.draw(rng, split, (0.5, 0.5, 0.5, 1.0))
            assert drawn.family == family.name and family.contains(drawn.spec, split)
            assert family_of(drawn.spec, split) == family.name
            assert family_of(drawn.spec, other) is None  # no unseen shape is a training shape, nor back


@pytest.mark.parametrize("split", SPLITS)
@pytest.mark.parametrize("family", FAMILIES, ids=_ids)
def test_every_family_spawns_and_settles_in_the_workspace(
    client: int, family: ShapeFamily, split: Split
) -> None:
    rng = np.random.default_rng(3)
    workspace = Workspace()
    for rest in family.rests or (UPRIGHT,):
        drawn = family.draw(rng, split, (0.5, 0.5, 0.5, 1.0))
        assert family.contains(drawn.spec, split)
        dims = np.array(drawn.spec.dimensions)
        assert all(lo <= d <= hi for d, (lo, hi) in zip(dims, family.ranges(split), strict=True))
        body = spawn(client, drawn.spec, (0.58, 0.0, 0.2), rest)
        low = p.getAABB(body, physicsClientId=client)[0][2]
        p.resetBasePositionAndOrientation(body, (0.58, 0.0, 0.2 - low + 0.002), rest, physicsClientId=client)
        settle(client, 480)
        position, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        velocity, spin = p.getBaseVelocity(body, physicsClientId=client)
        (_, _, low_z), (_, _, top) = p.getAABB(body, physicsClientId=client)
        assert workspace.contains(np.array(position)) and position[2] > 0.0, family.name
        assert np.linalg.norm(velocity) < 0.01 and np.linalg.norm(spin) < 0.5, f"{family.name} still moving"
        assert low_z > -0.003, f"{family.name} sank into the table"
        assert top > OBJECT_HEIGHT + 0.001, f"{family.name} lies below the heightmap's object threshold"
        assert sorted(spec_extents(drawn.spec))[1] < GRIPPER_OPENING
        if family.rests:  # a resting orientation is kept: the drawn pose is where it comes to rest
            turned = quat_to_matrix(quat)[:, 2] @ quat_to_matrix(rest)[:, 2]
            assert turned > 0.95, f"{family.name} toppled from its resting pose"
        p.removeBody(body, physicsClientId=client)


def test_a_cup_is_open_and_rests_at_its_bottom_offset(client: int) -> None:
    cup = ObjectSpec(kind="cup", dimensions=(0.06, 0.05, 0.07, 0.004))
    assert spec_extents(cup).tolist() == pytest.approx([0.06, 0.05, 0.07])
    body = spawn(client, cup, (0.58, 0.0, bottom_offset(cup)), UPRIGHT)
    assert p.getAABB(body, physicsClientId=client)[0][2] == pytest.approx(0.0, abs=1e-4)
    # A ray straight down the middle meets the floor, one wall thickness above the table.
    hit = p.rayTest((0.58, 0.0, 0.2), (0.58, 0.0, -0.1), physicsClientId=client)[0]
    assert hit[0] == body and hit[3][2] == pytest.approx(0.004, abs=1e-4)
    with pytest.raises(ValueError, match="no room inside"):
        ObjectSpec(kind="cup", dimensions=(0.02, 0.05, 0.07, 0.01))
    with pytest.raises(ValueError, match="1 dimensions"):
        ObjectSpec(kind="sphere", dimensions=(0.02, 0.03))


@pytest.mark.parametrize("split", SPLITS)
def test_family_clutter_is_seeded_and_holds_only_its_splits_shapes(split: Split) -> None:
    scene = make_scene("clutter", 6, seed=4, split=split, library="families")
    assert scene == make_scene("clutter", 6, seed=4, split=split, library="families")
    assert scene.objects != make_scene("clutter", 6, seed=5, split=split, library="families").objects
    assert len(scene.objects) == 6 and scene.metadata["library"] == "families"
    assert all(family_of(obj.spec, split) is not None for obj in scene.objects)


def test_training_draws_family_scenes_only_when_asked() -> None:
    families = SCENE_KINDS.index("families")
    assert scene_weights(TrainConfig(), 0)[families] == 0.0  # off by default
    episode = EpisodeConfig(shape_families_weight=1.0)
    weights = scene_weights(TrainConfig(episode=episode), 0)
    assert weights[families] == pytest.approx(1.0 / 2.0)  # beside clutter 0.6, adhesive 0.2, stack 0.2
    with pytest.raises(ValueError):
        EpisodeConfig(shape_families_weight=-0.1)


def test_the_training_cell_builds_family_scenes_of_training_shapes() -> None:
    spec = HeightmapSpec(x_min=0.36, x_max=0.808, y_min=-0.224, y_max=0.224, resolution=0.007)
    env = SimEnv(CellConfig(), spec, cameras=("overhead",), split="train", seed=0)
    try:
        env.reset(kind="families", objects=4, seed=9)
        assert env.scene is not None and env.scene.metadata["library"] == "families"
        assert [family_of(obj.spec, "train") is not None for obj in env.scene.objects] == [True] * 4
        assert env.objects_left == 4
    finally:
        env.close()


def test_adqn_sim_scene_writes_family_clutter_of_the_split_asked_for(tmp_path: Path) -> None:
    out = tmp_path / "unseen.json"
    argv = ["sim", "scene", "--library", "families", "--split", "test", "--objects", "4", "--seed", "4"]
    assert main([*argv, "--out", str(out)]) == 0
    scene = Scene.load(out)
    assert scene == make_scene("clutter", 4, seed=4, split="test", library="families")
    assert all(family_of(obj.spec, "test") is not None for obj in scene.objects)
