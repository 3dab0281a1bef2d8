"""VPG's hard test cases: the right blocks in the workspace, faithfully posed, resting after settling."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from adqn.cli import eval as eval_cli
from adqn.eval.cases import VPG_CASES_DIR
from adqn.sim.scene import Scene, SceneError, load_scene, settle
from adqn.sim.vpg_import import import_vpg_case, import_vpg_cases, vpg_shift
from hardware.config import Workspace
from hardware.pybullet.furniture import add_table, connect_direct

EXPECTED_COUNTS = [4, 5, 3, 5, 5, 6, 3, 6, 6, 5, 4]


@pytest.fixture(scope="module")
def scenes() -> list[Scene]:
    return import_vpg_cases(VPG_CASES_DIR)


def test_the_cases_ship_with_their_licence_and_are_evals_default() -> None:
    assert sorted(f.name for f in VPG_CASES_DIR.glob("test-10-obj-*.txt")) == [
        f"test-10-obj-{i:02d}.txt" for i in range(11)
    ]
    assert "BSD 2-Clause License" in (VPG_CASES_DIR / "LICENSE").read_text()
    assert "github.com/andyzeng/visual-pushing-grasping" in (VPG_CASES_DIR / "README.md").read_text()
    parser = argparse.ArgumentParser(prog="adqn")
    eval_cli.register(parser.add_subparsers(dest="command"))
    bare = parser.parse_args(["eval", "--vpg-cases", "--vpg-only", "--out", "x"])
    assert eval_cli.vpg_case_folder(bare.vpg_cases) == VPG_CASES_DIR
    named = parser.parse_args(["eval", "--vpg-cases", "bundled", "--out", "x"])
    assert eval_cli.vpg_case_folder(named.vpg_cases) == Path("bundled")  # a DIR is taken as given
    absent = parser.parse_args(["eval", "--out", "x"])
    assert eval_cli.vpg_case_folder(absent.vpg_cases) is None


def test_counts_match_vpg(scenes: list[Scene]) -> None:
    assert [len(scene.objects) for scene in scenes] == EXPECTED_COUNTS
    assert all(scene.split == "test" for scene in scenes)
    assert scenes[0].name == "vpg-test-10-obj-00"


@pytest.mark.parametrize("case", range(len(EXPECTED_COUNTS)))
def test_case_rests_on_the_table_as_given(scenes: list[Scene], case: int) -> None:
    """After 2 s every block lies on the table or on another block, where VPG had it (within 3 mm)."""
    scene = scenes[case]
    client = connect_direct()
    try:
        table = add_table(client)
        bodies = load_scene(client, scene)
        settle(client)
        for body, obj in zip(bodies, scene.objects, strict=True):
            position = np.array(p.getBasePositionAndOrientation(body, physicsClientId=client)[0])
            contacts = p.getContactPoints(bodyA=body, physicsClientId=client)
            supports = {c[2] for c in contacts}
            on_table_or_block = table in supports or bool(supports & set(bodies))
            speed = np.linalg.norm(p.getBaseVelocity(body, physicsClientId=client)[0])
            assert on_table_or_block, f"{scene.name}: {obj.spec.source} rests on nothing"
            assert min(c[8] for c in contacts) > -0.003, f"{scene.name}: {obj.spec.source} sank in"
            assert Workspace().contains(position) and position[2] > 0.0
            assert np.linalg.norm(position - obj.position) < 3e-3, f"{scene.name}: {obj.spec.source} moved"
            assert speed < 0.01
    finally:
        p.disconnect(physicsClientId=client)


def test_shift_maps_vpg_workspace_centre_onto_ours() -> None:
    assert vpg_shift(Workspace()) == pytest.approx((1.084, 0.0))
    assert vpg_shift(Workspace(x_min=0.3, x_max=0.7, y_min=-0.1, y_max=0.3)) == pytest.approx((1.0, 0.1))


def test_pose_conversion_by_hand(tmp_path: Path) -> None:
    """A cube (V-REP frame = OBJ frame) keeps its yaw; parked and out-of-workspace blocks are skipped."""
    case = tmp_path / "test-10-obj-99.txt"
    case.write_text(
        "4.obj 0.1 0.2 0.3 -0.5 0.1 0.026 0.0 0.0 0.3\n"
        "6.obj 0.1 0.2 0.3 -0.1 0.0 0.026 0.0 0.0 0.0\n"  # x beyond VPG's workspace
        "8.obj 0.1 0.2 0.3 -0.5 0.0 -726.0 0.0 0.0 0.0\n"  # parked far below the table
    )
    scene = import_vpg_case(case, table_height=0.05)
    assert len(scene.objects) == 1
    cube = scene.objects[0]
    assert cube.position == pytest.approx((0.584, 0.1, 0.076), abs=1e-4)  # the OBJ is 0.1 mm off-centre
    assert cube.quat_xyzw == pytest.approx((0.0, 0.0, math.sin(0.15), math.cos(0.15)))
    assert cube.spec.source == "vpg_blocks/4.obj" and cube.spec.rgba == (0.1, 0.2, 0.3, 1.0)


def test_arch_pose_uses_vrep_frame(tmp_path: Path) -> None:
    """V-REP's frame of the arch has its z along the OBJ's long x axis: identity angles stand it on end."""
    case = tmp_path / "case.txt"
    case.write_text("1.obj 0.5 0.5 0.5 -0.5 0.0 0.051 0.0 0.0 0.0\n")
    quat = import_vpg_case(case).objects[0].quat_xyzw
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    assert np.abs(R[:, 0]) == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)  # the OBJ x axis points up


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("4.obj 0.1 0.2 0.3 -0.5 0.1 0.026 0.0 0.0", r"case.txt:2: expected 'MESH r g b x y z"),
        ("4.obj 0.1 0.2 0.3 -0.5 abc 0.026 0.0 0.0 0.3", r"case.txt:2: could not convert"),
        ("5.obj 0.1 0.2 0.3 -0.5 0.1 0.026 0.0 0.0 0.3", r"case.txt:2: VPG has blocks"),
        ("4.obj 0.1 0.2 3.0 -0.5 0.1 0.026 0.0 0.0 0.3", r"case.txt:2: rgba values must lie in \[0, 1\]"),
    ],
)
def test_malformed_lines_are_named(tmp_path: Path, line: str, message: str) -> None:
    case = tmp_path / "case.txt"
    case.write_text("4.obj 0.1 0.2 0.3 -0.6 0.1 0.026 0.0 0.0 0.3\n" + line + "\n")
    with pytest.raises(SceneError, match=message):
        import_vpg_case(case)


def test_missing_case_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match=r"nothing\.txt"):
        import_vpg_case(tmp_path / "nothing.txt")
    with pytest.raises(SceneError, match="no VPG test cases"):
        import_vpg_cases(tmp_path)
