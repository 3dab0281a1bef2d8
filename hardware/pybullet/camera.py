"""A simulated D435-like RGB-D camera: TinyRenderer images plus Intel's depth-noise model.

The OpenGL matrices are built exactly from the pinhole intrinsics and the optical-frame pose, so a
point X in the camera frame renders at pixel K @ X / Z (OpenCV convention, pixel centres at integers).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from hardware.config import CameraMount
from hardware.errors import DeviceNotConnectedError
from hardware.interfaces import Clock, RGBDCamera
from hardware.pybullet.world import SimWorld
from hardware.transforms import Matrix4, invert
from hardware.types import CameraIntrinsics, RGBDFrame

# Optical frame (x right, y down, z forward) -> OpenGL eye frame (x right, y up, looking along -z).
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
# A pixel is a depth edge when a 4-neighbour differs by more than this (metres, plus a share of Z).
EDGE_JUMP = 0.01
EDGE_JUMP_RELATIVE = 0.02


def projection_matrix(intrinsics: CameraIntrinsics, *, near: float, far: float) -> NDArray[np.float64]:
    """OpenGL projection matrix (row-major 4x4) equivalent to pinhole intrinsics.

    TinyRenderer samples pixel column i at window x = i and image row r at window y = H - 1 - r (row 0
    is the top), so the principal point enters as cx and cy + 1 rather than OpenGL's usual half-pixel
    centres. With that, a camera-frame point X renders at the OpenCV pixel K @ X / Z.

    Raises:
        ValueError: if the clipping planes are not 0 < near < far.
    """
    if not 0.0 < near < far:
        raise ValueError(f"clipping planes must satisfy 0 < near < far, got near={near}, far={far}")
    w, h = intrinsics.width, intrinsics.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * intrinsics.fx / w
    P[0, 2] = 1.0 - 2.0 * intrinsics.cx / w
    P[1, 1] = 2.0 * intrinsics.fy / h
    P[1, 2] = 2.0 * (intrinsics.cy + 1.0) / h - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


def view_matrix(T_base_cam: Matrix4) -> NDArray[np.float64]:
    """OpenGL view matrix (row-major 4x4): base frame -> OpenGL eye frame of the optical frame."""
    return OPTICAL_TO_GL @ invert(T_base_cam)


def depth_from_buffer(buffer: NDArray[np.float32], *, near: float, far: float) -> NDArray[np.float32]:
    """Metric depth along the optical axis (z, not ray length) from an OpenGL [0, 1] depth buffer."""
    d = buffer.astype(np.float64)
    z = far * near / (far - (far - near) * d)
    return z.astype(np.float32)


class DepthNoise:
    """D435-like depth corruption: axial Gaussian, quantisation, edge holes, left band, range limits.

    Args:
        mount: supplies subpixel error, depth focal length, baseline, quantum and the valid range.
        fx: focal length (px) of the aligned image, used to size the left invalid band.
        seed: seed of the noise generator.
    """

    def __init__(self, mount: CameraMount, *, fx: float, seed: int = 0) -> None:
        self.mount = mount
        self.fx = fx
        self.rng = np.random.default_rng(seed)

    def sigma(self, z: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Intel's RMS depth error sigma_z = Z^2 s / (f_px B) in metres."""
        m = self.mount
        return np.asarray(z, dtype=np.float64) ** 2 * m.subpixel / (m.depth_focal_px * m.baseline)

    def apply(self, clean: NDArray[np.float32]) -> NDArray[np.float32]:
        """A noisy copy of a clean depth image (0 marks invalid pixels)."""
        m = self.mount
        # float32 keeps sub-micrometre resolution at these ranges and halves the cost.
        z = np.asarray(clean, dtype=np.float32)
        valid = z > 0
        scale = np.float32(m.subpixel / (m.depth_focal_px * m.baseline))
        noisy = z + self.rng.standard_normal(z.shape, dtype=np.float32) * (z * z * scale)
        if m.depth_quantum > 0:
            quantum = np.float32(m.depth_quantum)
            noisy = np.round(noisy / quantum) * quantum
        valid &= ~depth_edges(z)
        # The right imager does not see the leftmost B*f/Z pixels that the left (reference) imager sees.
        cols = np.arange(z.shape[1], dtype=np.float32)[None, :]
        valid &= cols * z >= np.float32(m.baseline * self.fx)
        valid &= (noisy >= m.min_depth) & (noisy <= m.max_depth)
        return np.where(valid, noisy, np.float32(0.0))


def depth_edges(z: NDArray[np.float32]) -> NDArray[np.bool_]:
    """Pixels next to a depth discontinuity (a 4-neighbour differs by a jump no stereo match survives)."""
    jump = np.zeros_like(z)
    dy = np.abs(np.diff(z, axis=0))
    dx = np.abs(np.diff(z, axis=1))
    jump[1:, :] = np.maximum(jump[1:, :], dy)
    jump[:-1, :] = np.maximum(jump[:-1, :], dy)
    jump[:, 1:] = np.maximum(jump[:, 1:], dx)
    jump[:, :-1] = np.maximum(jump[:, :-1], dx)
    return jump > EDGE_JUMP + EDGE_JUMP_RELATIVE * z


class SimCamera(RGBDCamera):
    """A camera rendered by PyBullet's TinyRenderer from a configured mount.

    Args:
        world: the simulated world to render.
        mount: intrinsics, pose and noise parameters.
        clock: stamps frames.
        flange_pose: callable returning T_base_flange; required for a flange mount.
        seed: seed of the depth-noise generator.
        noise: corrupt depth with the D435 model; defaults to ``mount.noise``.
        near: near clipping plane (m).
        far: far clipping plane (m).
    """

    def __init__(
        self,
        world: SimWorld,
        mount: CameraMount,
        *,
        clock: Clock,
        flange_pose: Callable[[], Matrix4] | None = None,
        seed: int = 0,
        noise: bool | None = None,
        near: float = 0.02,
        far: float = 5.0,
    ) -> None:
        if mount.mount == "flange" and flange_pose is None:
            raise ValueError(f"camera {mount.name!r} is on the flange; pass flange_pose to locate it")
        self.world = world
        self.mount = mount
        self.clock = clock
        self.flange_pose = flange_pose
        self.noise_enabled = mount.noise if noise is None else noise
        self.near = near
        self.far = far
        self._intrinsics = CameraIntrinsics(
            width=mount.width, height=mount.height, fx=mount.fx, fy=mount.fy, cx=mount.cx, cy=mount.cy
        )
        self._projection = projection_matrix(self._intrinsics, near=near, far=far)
        self.noise_model = DepthNoise(mount, fx=mount.fx, seed=seed)
        self._connected = False

    @property
    def name(self) -> str:
        """Camera name in the cell configuration."""
        return self.mount.name

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the aligned colour and depth images."""
        return self._intrinsics

    @property
    def is_connected(self) -> bool:
        """Whether the camera is ready and its world is open."""
        return self._connected and self.world.is_connected

    def connect(self) -> None:
        """Mark the camera ready (rendering needs no setup)."""
        self._connected = True

    def disconnect(self) -> None:
        """Mark the camera stopped (idempotent)."""
        self._connected = False

    def T_base_cam(self) -> Matrix4:
        """Current pose of the optical frame in the base frame (follows the flange for wrist mounts)."""
        if self.mount.mount == "fixed":
            return self.mount.T_mount_cam
        assert self.flange_pose is not None  # checked in the constructor
        return self.flange_pose() @ self.mount.T_mount_cam

    def capture(self) -> RGBDFrame:
        """Render one aligned frame, with D435-like depth noise unless disabled.

        Raises:
            DeviceNotConnectedError: if called before ``connect()``.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError(f"camera {self.name!r} is not connected; call connect() first")
        T_base_cam = self.T_base_cam()
        color, clean = self._render(T_base_cam)
        depth = self.noise_model.apply(clean) if self.noise_enabled else clean
        return RGBDFrame(
            color=color,
            depth=depth,
            intrinsics=self._intrinsics,
            T_base_cam=T_base_cam,
            stamp=self.clock.now(),
            camera=self.name,
        )

    def render_clean_depth(self) -> NDArray[np.float32]:
        """PyBullet's noiseless depth (m along the optical axis) from the current camera pose."""
        return self._render(self.T_base_cam())[1]

    def _render(self, T_base_cam: Matrix4) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        w, h = self._intrinsics.width, self._intrinsics.height
        # PyBullet takes column-major (OpenGL) matrices: the transpose, flattened row by row.
        _, _, rgba, buffer, _ = p.getCameraImage(
            w,
            h,
            viewMatrix=view_matrix(T_base_cam).T.flatten().tolist(),
            projectionMatrix=self._projection.T.flatten().tolist(),
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.world.client,
        )
        color = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
        depth = depth_from_buffer(
            np.asarray(buffer, dtype=np.float32).reshape(h, w), near=self.near, far=self.far
        )
        # Nothing rendered (background) reads as the far plane: no return, so invalid.
        depth[depth >= self.far * 0.999] = 0.0
        return color, depth
