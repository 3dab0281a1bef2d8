"""The simulated D435: projection round trip and the depth-noise model against PyBullet's clean depth."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from hardware.config import CameraMount, CellConfig, look_at_quat
from hardware.errors import DeviceNotConnectedError
from hardware.primitives import move_to_observation
from hardware.pybullet.camera import SimCamera, projection_matrix
from hardware.pybullet.cell import build_sim_cell
from hardware.pybullet.world import SimClock, SimWorld
from hardware.transforms import invert
from hardware.types import CameraIntrinsics

# Over the table, with the bin outside the view even from 0.8 m.
CENTER = (0.70, -0.20)


@pytest.fixture
def world() -> Iterator[SimWorld]:
    """A bare world (table and bin, no robot) so nothing but the table is under the camera."""
    sim = SimWorld(CellConfig())
    yield sim
    sim.close()


def down_camera(
    world: SimWorld,
    height: float,
    *,
    seed: int = 0,
    center: tuple[float, float] = CENTER,
    **overrides: float,
) -> SimCamera:
    """A connected camera looking straight down at ``center`` on the table from ``height``."""
    eye = (center[0], center[1], height)
    quat = look_at_quat(eye, (center[0], center[1], 0.0))
    mount = CameraMount(name="down", position=eye, quat_xyzw=quat, **overrides)  # type: ignore[arg-type]
    camera = SimCamera(world, mount, clock=SimClock(world), seed=seed)
    camera.connect()
    return camera


def add_box(world: SimWorld, center: tuple[float, float, float], half: tuple[float, float, float]) -> int:
    """A static red box (collision and visual) centred at ``center``."""
    cid = world.client
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    visual = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[1, 0, 0, 1], physicsClientId=cid)
    return int(p.createMultiBody(0.0, shape, visual, list(center), physicsClientId=cid))


@pytest.mark.parametrize("height", [0.5, 0.8])
def test_axial_noise_matches_the_d435_model_without_quantisation(world: SimWorld, height: float) -> None:
    camera = down_camera(world, height, depth_quantum=0.0)
    clean = camera.render_clean_depth()
    noisy = camera.capture().depth
    valid = (noisy > 0) & (clean > 0)
    assert valid.mean() > 0.8
    error = (noisy - clean)[valid].astype(np.float64)
    expected = camera.noise_model.sigma(height)
    assert float(clean[valid].mean()) == pytest.approx(height, abs=1e-4)
    # ~250k pixels estimate sigma to ~0.2 %, so 3 % is ample and far inside the required 20 %.
    assert error.std() == pytest.approx(expected, rel=0.03)
    assert abs(error.mean()) < 0.05 * expected


def test_noise_grows_with_the_square_of_depth(world: SimWorld) -> None:
    sigmas = []
    for height in (0.5, 0.8):
        camera = down_camera(world, height, depth_quantum=0.0)
        clean = camera.render_clean_depth()
        noisy = camera.capture().depth
        valid = (noisy > 0) & (clean > 0)
        sigmas.append(float((noisy - clean)[valid].std()))
    assert sigmas[1] / sigmas[0] == pytest.approx((0.8 / 0.5) ** 2, rel=0.03)


@pytest.mark.parametrize("height", [0.5, 0.8])
def test_quantised_depth_adds_a_uniform_rounding_term(world: SimWorld, height: float) -> None:
    quantum = 0.001
    camera = down_camera(world, height, depth_quantum=quantum)
    clean = camera.render_clean_depth()
    noisy = camera.capture().depth
    valid = (noisy > 0) & (clean > 0)
    steps = noisy[valid].astype(np.float64) / quantum
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    # Rounding to a grid of q adds an independent error uniform on [-q/2, q/2]: variance q^2 / 12.
    expected = float(np.hypot(camera.noise_model.sigma(height), quantum / np.sqrt(12.0)))
    error = (noisy - clean)[valid].astype(np.float64)
    assert error.std() == pytest.approx(expected, rel=0.03)


def test_invalid_band_on_the_left_is_baseline_times_focal_over_depth(world: SimWorld) -> None:
    height = 0.5
    camera = down_camera(world, height)
    depth = camera.capture().depth
    band = camera.mount.baseline * camera.mount.fx / height  # 61 px
    assert (depth[:, : int(band) - 1] == 0).all()
    assert (depth[:, int(band) + 2 :] > 0).all()


def test_depth_edges_become_holes(world: SimWorld) -> None:
    add_box(world, (CENTER[0], CENTER[1], 0.025), (0.025, 0.025, 0.025))
    camera = down_camera(world, 0.6)
    clean = camera.render_clean_depth()
    depth = camera.capture().depth
    on_box = np.abs(clean - 0.55) < 0.002
    rows, cols = np.nonzero(on_box)
    # The box top's outline: its first and last rows and columns border the 5 cm drop to the table.
    border = np.zeros_like(on_box)
    border[rows.min(), cols.min() : cols.max() + 1] = True
    border[rows.max(), cols.min() : cols.max() + 1] = True
    border[rows.min() : rows.max() + 1, cols.min()] = True
    border[rows.min() : rows.max() + 1, cols.max()] = True
    assert (depth[border] == 0).all()
    inner = on_box.copy()
    inner[: rows.min() + 2] = inner[rows.max() - 1 :] = False
    inner[:, : cols.min() + 2] = inner[:, cols.max() - 1 :] = False
    assert inner.sum() > 1000 and (depth[inner] > 0).all()
    np.testing.assert_allclose(depth[inner].mean(), 0.55, atol=5e-4)


def test_depth_closer_than_the_minimum_is_invalid(world: SimWorld) -> None:
    camera = down_camera(world, 0.15)
    assert (camera.render_clean_depth() > 0).all()
    assert (camera.capture().depth == 0).all()


def test_noise_is_repeatable_by_seed(world: SimWorld) -> None:
    first = down_camera(world, 0.5, seed=3).capture().depth
    again = down_camera(world, 0.5, seed=3).capture().depth
    other = down_camera(world, 0.5, seed=4).capture().depth
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_noise_off_gives_the_clean_depth(world: SimWorld) -> None:
    camera = down_camera(world, 0.5, noise=False)
    np.testing.assert_array_equal(camera.capture().depth, camera.render_clean_depth())


@pytest.mark.parametrize("view", ["down", "oblique"])
def test_a_known_point_renders_at_its_projected_pixel(world: SimWorld, view: str) -> None:
    if view == "down":
        camera = down_camera(world, 0.5, center=(0.584, 0.0), noise=False)
    else:
        mount = CellConfig().camera("oblique").model_copy(update={"noise": False})
        camera = SimCamera(world, mount, clock=SimClock(world))
        camera.connect()
    K = camera.intrinsics.matrix
    for point in [(0.65, 0.05, 0.05), (0.50, -0.10, 0.01), (0.70, 0.15, 0.0)]:
        # A thin square parallel to the table: its image centroid is the image of its centre.
        marker = add_box(world, point, (0.01, 0.01, 0.0005))
        frame = camera.capture()
        p.removeBody(marker, physicsClientId=world.client)
        red = (frame.color[:, :, 0] > 150) & (frame.color[:, :, 1] < 60)
        rows, cols = np.nonzero(red)
        assert red.sum() > 50
        top = np.array([point[0], point[1], point[2] + 0.0005, 1.0])
        X_cam = (invert(frame.T_base_cam) @ top)[:3]
        u, v, w = K @ X_cam
        assert cols.mean() == pytest.approx(u / w, abs=1.0)
        assert rows.mean() == pytest.approx(v / w, abs=1.0)
        # Depth is the z coordinate in the optical frame, not the ray length.
        pixel = (int(np.rint(v / w)), int(np.rint(u / w)))
        assert frame.depth[pixel] == pytest.approx(X_cam[2], abs=1.5e-3)


def test_flange_camera_follows_the_arm() -> None:
    config = CellConfig()
    with build_sim_cell(config) as cell:
        camera = cell.camera("wrist")
        mount = config.camera("wrist")
        before = camera.capture()
        np.testing.assert_allclose(before.T_base_cam, cell.arm.flange_pose() @ mount.T_mount_cam, atol=1e-9)
        move_to_observation(cell)
        after = camera.capture()
        np.testing.assert_allclose(after.T_base_cam, cell.arm.flange_pose() @ mount.T_mount_cam, atol=1e-9)
        assert not np.allclose(after.T_base_cam, before.T_base_cam, atol=1e-3)
        assert after.stamp > before.stamp


def test_capture_needs_connect_and_sane_clipping(world: SimWorld) -> None:
    mount = CameraMount(name="c", position=(0.5, 0.0, 0.5), quat_xyzw=(1.0, 0.0, 0.0, 0.0))
    camera = SimCamera(world, mount, clock=SimClock(world))
    with pytest.raises(DeviceNotConnectedError):
        camera.capture()
    intrinsics = CameraIntrinsics(width=640, height=480, fx=610, fy=610, cx=320, cy=240)
    with pytest.raises(ValueError, match="near"):
        projection_matrix(intrinsics, near=0.5, far=0.1)
    flange = CameraMount(name="w", mount="flange", position=(0, 0, 0), quat_xyzw=(0, 0, 0, 1))
    with pytest.raises(ValueError, match="flange_pose"):
        SimCamera(world, flange, clock=SimClock(world))
