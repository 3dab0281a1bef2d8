"""A simulated cell that differs from what it believes: parsing, and its effect on real PyBullet frames."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import numpy as np
import pytest

from adqn.cli.args import perturb_arg
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.sim.env import SimEnv
from adqn.sim.perturb import (
    Perturbation,
    PerturbationError,
    moved_mount,
    parse_perturbations,
    perturb_cell,
)
from hardware.config import CellConfig
from hardware.pybullet.camera import SimCamera
from hardware.transforms import rotation_angle

SPEC = HeightmapSpec(x_min=0.36, x_max=0.808, y_min=-0.224, y_max=0.224, resolution=0.002)
CAMERAS = ("overhead",)


def _env(*, noise: bool = True, seed: int = 3, **kwargs: object) -> SimEnv:
    base = CellConfig()
    cell = base.model_copy(update={"cameras": [c.model_copy(update={"noise": noise}) for c in base.cameras]})
    env = SimEnv(cell, SPEC, cameras=CAMERAS, split="test", seed=seed, **kwargs)  # type: ignore[arg-type]
    env.reset(kind="clutter", objects=3, seed=6)
    return env


def _camera(env: SimEnv) -> SimCamera:
    camera = env.cell.cameras["overhead"]
    assert isinstance(camera, SimCamera)
    return camera


@pytest.fixture
def envs() -> Iterator[list[SimEnv]]:
    made: list[SimEnv] = []
    yield made
    for env in made:
        env.close()


def test_items_parse_into_one_perturbation() -> None:
    p = parse_perturbations(["camera_mm=3", "camera_deg=0.5", " depth_noise=2", "tilt_deg=15"])
    assert (p.camera_mm, p.camera_deg, p.depth_noise, p.tilt_deg) == (3.0, 0.5, 2.0, 15.0)
    assert p.describe() == "camera_mm=3 camera_deg=0.5 depth_noise=2 tilt_deg=15"
    assert parse_perturbations([]).is_neutral and parse_perturbations([]).describe() == "none"


@pytest.mark.parametrize(
    ("items", "words"),
    [
        (["camera_cm=3"], "unknown perturbation key(s) ['camera_cm']; valid keys: camera_mm in [0, 50]"),
        (["camera_mm"], "expected KEY=VALUE; valid keys: camera_mm"),
        (["camera_mm=three"], "'three' is not a number"),
        (["camera_mm=1", "camera_mm=2"], "'camera_mm' is given twice"),
        (["tilt_deg=60"], "tilt_deg=60 is out of range [0, 40]"),
        (["camera_mm=-1"], "camera_mm=-1 is out of range [0, 50]"),
        (["depth_noise=nan"], "depth_noise=nan is out of range"),
        (["depth_holes=1.5"], "depth_holes=1.5 must be a whole number"),
    ],
)
def test_bad_items_are_refused_saying_what_is_valid(items: list[str], words: str) -> None:
    with pytest.raises(PerturbationError) as err:
        parse_perturbations(items)
    assert words in str(err.value)


def test_the_command_line_refuses_a_bad_item_while_parsing() -> None:
    assert perturb_arg("depth_noise=2") == "depth_noise=2"
    with pytest.raises(argparse.ArgumentTypeError, match="valid keys: camera_mm"):
        perturb_arg("noise=2")


def test_a_tilted_or_raised_camera_still_aims_at_the_same_table_point() -> None:
    overhead = CellConfig().camera("overhead")
    for tilt, height in [(15.0, 0.0), (30.0, 0.0), (0.0, 100.0), (15.0, -50.0)]:
        moved = moved_mount(overhead, Perturbation(tilt_deg=tilt, height_mm=height), table_height=0.0)
        T0, T1 = overhead.T_mount_cam, moved.T_mount_cam
        # Angles of the optical axis from straight down; the overhead camera's starts at 0.008 deg.
        a0, a1 = np.arccos(-T0[2, 2]), np.arccos(-T1[2, 2])
        assert np.degrees(a1) == pytest.approx(np.degrees(a0) + tilt, abs=0.01)
        aim0 = T0[:3, 3] - T0[:3, 2] * T0[2, 3] / T0[2, 2]
        aim1 = T1[:3, 3] - T1[:3, 2] * T1[2, 3] / T1[2, 2]
        np.testing.assert_allclose(aim1, aim0, atol=1e-9)
        distance = np.linalg.norm(T0[:3, 3] - aim0)
        assert T1[2, 3] - T0[2, 3] == pytest.approx(distance * (np.cos(a1) - np.cos(a0)) + height / 1000.0)
    oblique = CellConfig().camera("oblique")
    lowered = moved_mount(oblique, Perturbation(tilt_deg=15.0), table_height=0.0)
    assert lowered.position[2] < oblique.position[2]  # swung away from vertical, not towards it


def test_no_perturbation_reproduces_the_unperturbed_heightmaps_exactly(envs: list[SimEnv]) -> None:
    plain, neutral = _env(), _env()
    envs += [plain, neutral]
    # The neutral path of every function, applied for real: nothing re-mounted, poses times identity.
    neutral.view_errors = perturb_cell(neutral.cell, Perturbation(), cameras=CAMERAS, seed=3)
    a, b = plain.observe(), neutral.observe()
    for name in ("color", "valid", "depth"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _centroid_and_top(h: Heightmaps) -> tuple[np.ndarray, float]:
    """The object's centre on the table (x, y: columns run along x, rows along y) and its top's height."""
    rows, cols = np.nonzero(h.depth > 0.01)
    return SPEC.pixel_to_base(rows.mean(), cols.mean())[:2], float(np.median(h.depth[rows, cols]))


def test_a_calibration_error_shifts_the_fused_heightmap_by_the_believed_offset(envs: list[SimEnv]) -> None:
    plain, wrong = _env(noise=False), _env(noise=False, perturbation=Perturbation(camera_mm=10.0))
    envs += [plain, wrong]
    true_pose = plain.capture()[0].T_base_cam
    believed = wrong.capture()[0].T_base_cam
    np.testing.assert_array_equal(_camera(wrong).T_base_cam(), true_pose)  # rendered true
    offset = believed[:3, 3] - true_pose[:3, 3]
    assert np.linalg.norm(offset) == pytest.approx(0.010)
    (xy0, top0), (xy1, top1) = _centroid_and_top(plain.observe()), _centroid_and_top(wrong.observe())
    np.testing.assert_allclose(xy1 - xy0, offset[:2], atol=0.0015)
    assert top1 - top0 == pytest.approx(offset[2], abs=0.0015)


def test_a_rotation_error_turns_the_believed_pose_by_that_angle(envs: list[SimEnv]) -> None:
    plain, wrong = _env(), _env(perturbation=Perturbation(camera_deg=1.0))
    envs += [plain, wrong]
    R0, R1 = plain.capture()[0].T_base_cam[:3, :3], wrong.capture()[0].T_base_cam[:3, :3]
    assert np.degrees(rotation_angle(R0, R1)) == pytest.approx(1.0, abs=1e-6)


def test_perturbations_are_drawn_from_the_run_seed(envs: list[SimEnv]) -> None:
    perturbation = Perturbation(camera_mm=3.0, camera_deg=1.0, color_cast=0.2)
    a, b, c = (_env(seed=s, perturbation=perturbation) for s in (3, 3, 4))
    envs += [a, b, c]
    fa, fb, fc = (e.capture()[0] for e in (a, b, c))
    np.testing.assert_array_equal(fa.T_base_cam, fb.T_base_cam)
    np.testing.assert_array_equal(fa.color, fb.color)
    assert not np.allclose(fa.T_base_cam, fc.T_base_cam)


def _noise_rms(env: SimEnv) -> float:
    clean, noisy = _camera(env).render_clean_depth(), env.capture()[0].depth
    both = (clean > 0) & (noisy > 0)
    return float(np.sqrt(np.mean((noisy[both] - clean[both]) ** 2)))


def test_the_depth_noise_factor_scales_the_d435_noise(envs: list[SimEnv]) -> None:
    one, two, three = (_env(perturbation=Perturbation(depth_noise=k)) for k in (1.0, 2.0, 3.0))
    envs += [one, two, three]
    rms = [_noise_rms(e) for e in (one, two, three)]
    assert rms[1] / rms[0] == pytest.approx(2.0, rel=0.08)
    assert rms[2] / rms[0] == pytest.approx(3.0, rel=0.08)


def test_the_holes_factor_widens_the_d435_holes(envs: list[SimEnv]) -> None:
    one, three = _env(), _env(perturbation=Perturbation(depth_holes=3.0))
    envs += [one, three]
    # Right of the left band (about 40 px at this range): the holes at the object's edges.
    holes = [int(np.sum(e.capture()[0].depth[:, 80:] == 0)) for e in (one, three)]
    assert holes[0] > 0
    assert 2.0 < holes[1] / holes[0] < 4.0  # bands 2 px -> 6 px wide across each edge


def test_domain_randomisation_draws_a_fresh_cell_each_reset_without_compounding(envs: list[SimEnv]) -> None:
    env = _env(randomise=Perturbation(tilt_deg=20.0, camera_mm=5.0))
    envs.append(env)
    configured = CellConfig().camera("overhead").T_mount_cam
    tilts = []
    for seed in (6, 7, 8):
        env.reset(kind="clutter", objects=1, seed=seed)
        T = _camera(env).T_base_cam()
        tilts.append(np.degrees(rotation_angle(configured[:3, :3], T[:3, :3])))
        offset = env.capture()[0].T_base_cam[:3, 3] - T[:3, 3]
        assert np.linalg.norm(offset) <= 0.005 + 1e-9
    assert all(0.0 <= t <= 20.0 + 1e-6 for t in tilts) and len(set(np.round(tilts, 6))) == 3
