"""The object library: the train/test split, gripper-sized rescaling, every kind spawning and resting."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from pydantic import ValidationError

from adqn.sim.collision_meshes import mesh_volume, read_obj
from adqn.sim.env import SimEnv
from adqn.sim.objects import (
    TEST_IDS,
    TRAIN_IDS,
    ObjectSpec,
    bottom_offset,
    check_split,
    collision_mesh_path,
    mesh_path,
    spawn,
    spec_extents,
    urdf_extents,
    urdf_problem,
    urdf_spec,
    usable_urdf_ids,
    vpg_block,
)
from adqn.sim.scene import Scene, SceneObject, settle
from adqn.sim.shapes import prism_mesh


def test_split_is_fixed_and_disjoint() -> None:
    assert set(TRAIN_IDS) == set(range(900))
    assert set(TEST_IDS) == set(range(900, 1000))
    check_split(899, "train")
    check_split(950, "test")
    with pytest.raises(ValueError, match="test object"):
        check_split(900, "train")
    with pytest.raises(ValueError, match="0 to 999"):
        check_split(1000, "test")
    with pytest.raises(ValueError, match="test object"):
        urdf_spec(999, split="train")


def test_misbehaving_urdfs_are_left_out_with_a_reason() -> None:
    assert "not finite" in str(urdf_problem(168))
    assert "outside the shape" in str(urdf_problem(824))
    assert "flat sheet" in str(urdf_problem(295))
    usable = usable_urdf_ids("train")
    assert {168, 824, 295}.isdisjoint(usable)
    assert len(usable) >= 890 and max(usable) < 900
    assert min(usable_urdf_ids("test")) >= 900
    with pytest.raises(ValueError, match="left out"):
        urdf_spec(168, split="train")


def test_rescaled_urdfs_fit_the_gripper() -> None:
    rng = np.random.default_rng(0)
    for urdf_id in rng.choice(usable_urdf_ids("train"), size=40, replace=False):
        spec = urdf_spec(int(urdf_id), split="train", largest=0.085)
        sides = np.sort(spec_extents(spec))
        assert 0.03 - 1e-9 <= sides[2] <= 0.09, urdf_id
        assert sides[1] <= 0.065 + 1e-9, urdf_id  # the narrower horizontal side fits the 85 mm jaws
        assert np.allclose(sides, np.sort(urdf_extents(int(urdf_id)) * spec.scale))


KINDS = [
    ObjectSpec(kind="box", dimensions=(0.06, 0.03, 0.04)),
    ObjectSpec(kind="cylinder", dimensions=(0.015, 0.08)),
    ObjectSpec(kind="prism", dimensions=(0.05, 0.03, 0.04)),
    ObjectSpec(kind="arch", dimensions=(0.09, 0.03, 0.05), scale=0.8),
    ObjectSpec(kind="mesh", source=vpg_block("1")),
    ObjectSpec(kind="mesh", source=vpg_block("8.obj")),
]


@pytest.mark.parametrize("spec", KINDS, ids=lambda s: f"{s.kind}-{s.source}")
def test_each_kind_stands_where_placed(client: int, spec: ObjectSpec) -> None:
    """Placed upright just above the table, an object settles straight down and stays put."""
    z = bottom_offset(spec) + 0.002
    body = spawn(client, spec, (0.55, 0.0, z), (0.0, 0.0, 0.0, 1.0))
    settle(client)
    position, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
    lowest = p.getAABB(body, physicsClientId=client)[0][2]
    assert np.linalg.norm(np.subtract(position, (0.55, 0.0, z - 0.002))) < 2e-3
    assert abs(quat[3]) > 0.999
    assert -0.003 < lowest < 0.003  # resting on the table top, not sunk into it
    assert p.getDynamicsInfo(body, -1, physicsClientId=client)[0] == pytest.approx(spec.mass)
    assert p.getDynamicsInfo(body, -1, physicsClientId=client)[1] == pytest.approx(spec.lateral_friction)


def test_urdf_object_comes_to_rest_on_the_table(client: int) -> None:
    spec = urdf_spec(42, split="train", rgba=(0.9, 0.3, 0.25, 1.0))
    body = spawn(client, spec, (0.55, 0.0, 0.1), (0.3, 0.2, 0.1, 0.927))
    settle(client)
    speed = np.linalg.norm(p.getBaseVelocity(body, physicsClientId=client)[0])
    contacts = p.getContactPoints(bodyA=body, physicsClientId=client)
    assert speed < 0.01
    assert contacts and min(c[8] for c in contacts) > -0.002  # touching the table, not sunk into it
    assert p.getDynamicsInfo(body, -1, physicsClientId=client)[0] == pytest.approx(spec.mass)
    assert p.getVisualShapeData(body, physicsClientId=client)[0][7] == pytest.approx(spec.rgba)


def test_prism_faces_are_wound_outward() -> None:
    """Each triangle is counter-clockwise seen from outside, and its normal points out of the prism."""
    vertices, indices, normals = prism_mesh(0.05, 0.03, 0.04)
    points, directions = np.asarray(vertices), np.asarray(normals)
    for k in range(0, len(indices), 3):
        a, b, c = points[indices[k : k + 3]]
        winding = np.cross(b - a, c - a)
        assert np.dot(winding, (a + b + c) / 3) > 0  # the centre of mass, at the origin, is behind it
        assert np.allclose(directions[indices[k]], winding / np.linalg.norm(winding))


def test_a_prism_is_seen_whole_by_the_cameras(env: SimEnv) -> None:
    """The cameras see a lone prism's sloped faces, not only its base: most of its footprint stands out
    of the heightmap, up to about its apex height."""
    spec = ObjectSpec(kind="prism", dimensions=(0.067, 0.063, 0.035))
    env.reset(
        scene=Scene(
            objects=[
                SceneObject(spec=spec, position=(0.58, 0.0, bottom_offset(spec)), quat_xyzw=(0, 0, 0, 1))
            ]
        )
    )
    depth = env.observe().depth
    footprint_cells = 0.067 * 0.063 / env.spec.resolution**2
    assert np.count_nonzero(depth > 0.010) > 0.6 * footprint_cells
    assert 0.030 < float(depth.max()) < 0.045


@pytest.mark.parametrize("spec", [KINDS[3], KINDS[4]], ids=["procedural arch", "VPG arch"])
def test_arch_openings_are_free(client: int, spec: ObjectSpec) -> None:
    """Collision follows the concave shape: a ray passes under the arch and the beam still blocks one."""
    body = spawn(client, spec, (0.55, 0.0, bottom_offset(spec)), (0.0, 0.0, 0.0, 1.0))
    height = float(spec_extents(spec)[2])
    through_opening = p.rayTest([0.55, -0.2, 0.008], [0.55, 0.2, 0.008], physicsClientId=client)[0]
    through_beam = p.rayTest(
        [0.55, -0.2, height - 0.005], [0.55, 0.2, height - 0.005], physicsClientId=client
    )
    assert through_opening[0] == -1
    assert through_beam[0][0] == body


def test_arch_decomposition_is_tight() -> None:
    """The committed convex parts cover the arch and add little volume to it."""
    visual, parts_file = mesh_path(vpg_block("1")), collision_mesh_path(vpg_block("1"))
    assert parts_file.name == "1_convex.obj"
    vertices, triangles = read_obj(visual)
    part_vertices, part_triangles = read_obj(parts_file)
    assert 1.0 < mesh_volume(part_vertices, part_triangles) / mesh_volume(vertices, triangles) < 1.01
    assert parts_file.read_text().count("\no ") >= 4


def test_bad_specs_are_refused() -> None:
    with pytest.raises(ValidationError, match="needs 3 dimensions"):
        ObjectSpec(kind="box", dimensions=(0.1, 0.1))
    with pytest.raises(ValidationError, match="source must be empty"):
        ObjectSpec(kind="box", source="4", dimensions=(0.1, 0.1, 0.1))
    with pytest.raises(ValidationError, match="three-digit"):
        ObjectSpec(kind="urdf", source="42")
    with pytest.raises(ValidationError, match="package data folder"):
        ObjectSpec(kind="mesh", source="../objects.py")
    with pytest.raises(ValidationError, match="rgba"):
        ObjectSpec(kind="cylinder", dimensions=(0.02, 0.05), rgba=(1.0, 0.5, 2.0, 1.0))
    with pytest.raises(ValueError, match="VPG has blocks"):
        vpg_block("5")
