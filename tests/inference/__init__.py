"""Shared by the inference and server tests: a tiny exported model and synthetic RGB-D scenes.

The model is a randomly initialised network of the real architecture, small enough to run in tens of
milliseconds, exported once per test session through the real ``export_checkpoint``.
"""

from __future__ import annotations

import atexit
import functools
import math
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from adqn.inference.export import export_checkpoint
from adqn.model.config import ModelConfig
from adqn.model.network import build_network
from adqn.perception.grid import HeightmapSpec
from hardware.transforms import make_transform
from hardware.types import CameraIntrinsics, RGBDFrame

# 32 x 32 pixels of 4 mm centred in the default workspace.
TINY_SPEC = HeightmapSpec(x_min=0.52, x_max=0.648, y_min=-0.064, y_max=0.064, resolution=0.004)
TINY_CONFIG = ModelConfig(
    trunk_depth=18,
    trunk_width=8,
    trunk_channels=16,
    fused_channels=16,
    head_channels=8,
    cbam_reduction=4,
    heightmap_size=32,
)
TABLE_RGB = (120, 110, 100)


def write_checkpoint(path: Path, *, seed: int = 0, config: ModelConfig = TINY_CONFIG) -> Path:
    """Save a checkpoint of a randomly initialised network in the trainer's format."""
    torch.manual_seed(seed)
    network = build_network(config)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "model_state": network.state_dict(),
            "model_config": config.model_dump(),
            "heightmap_spec": TINY_SPEC.model_dump(),
            "method": "adqn",
            "preset": "cpu",
            "actions": 123,
            "run": "tiny-test",
            "train_command": "adqn train --preset cpu",
            "commit": None,
            # Training state rides along in the trainer's checkpoints, numpy values included.
            "state": {"epsilon": np.float64(0.01), "recent": np.zeros(3)},
        },
        path,
    )
    return path


@functools.cache
def tiny_model() -> Path:
    """The tiny model exported once per session (verified on 50 states); returns the .onnx path."""
    root = Path(tempfile.mkdtemp(prefix="adqn-tiny-model-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    checkpoint = write_checkpoint(root / "run" / "checkpoints" / "latest.pt")
    out = root / "models" / "tiny.onnx"
    export_checkpoint(checkpoint.parent.parent, out, verify_states=50)
    return out


@dataclass(frozen=True)
class Box:
    """A box standing on the table: centre (x, y), half sizes (m), yaw (rad), colour."""

    x: float
    y: float
    half: tuple[float, float, float]
    yaw: float
    rgb: tuple[int, int, int]


def random_boxes(seed: int, *, count: int = 4, spec: HeightmapSpec = TINY_SPEC) -> list[Box]:
    """Boxes placed inside the workspace, deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(count):
        x = rng.uniform(spec.x_min + 0.02, spec.x_max - 0.02)
        y = rng.uniform(spec.y_min + 0.02, spec.y_max - 0.02)
        half = (rng.uniform(0.008, 0.02), rng.uniform(0.008, 0.02), rng.uniform(0.01, 0.04))
        rgb = tuple(int(v) for v in rng.integers(0, 256, size=3))
        boxes.append(Box(x, y, half, float(rng.uniform(0, math.pi)), rgb))  # type: ignore[arg-type]
    return boxes


def overhead_pose(*, height: float = 0.5, x: float = 0.584, y: float = 0.0) -> np.ndarray:
    """T_base_cam of a camera looking straight down (optical x along base -y, y along base -x)."""
    rotation = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    return make_transform(rotation, [x, y, height])


def oblique_pose() -> np.ndarray:
    """T_base_cam of a camera 0.45 m up and 0.3 m to the side, tilted to look at the workspace centre."""
    eye = np.array([0.584, -0.3, 0.45])
    z = np.array([0.584, 0.0, 0.0]) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, -1.0])
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack([x, np.cross(z, x), z]), eye)


def render_frame(
    boxes: list[Box], T_base_cam: np.ndarray, *, intrinsics: CameraIntrinsics | None = None
) -> RGBDFrame:
    """Ray-cast an RGB-D frame of boxes on the table plane z = 0 (exact depth, no noise)."""
    k = intrinsics or CameraIntrinsics(width=160, height=120, fx=300.0, fy=300.0, cx=79.5, cy=59.5)
    v, u = np.mgrid[0 : k.height, 0 : k.width].astype(np.float64)
    rays_cam = np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    rays = rays_cam @ T_base_cam[:3, :3].T  # base-frame directions whose camera z component is 1
    origin = T_base_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(rays[:, 2] < 0, -origin[2] / rays[:, 2], np.inf)
    color = np.tile(np.array(TABLE_RGB, dtype=np.uint8), (len(rays), 1))
    for box in boxes:
        c, s = math.cos(box.yaw), math.sin(box.yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        centre = np.array([box.x, box.y, box.half[2]])
        o = R.T @ (origin - centre)
        d = rays @ R
        half = np.array(box.half)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-half - o) / d, (half - o) / d
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_far >= t_near) & (t_near > 0) & (t_near < depth)
        depth[hit] = t_near[hit]
        color[hit] = box.rgb
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32).reshape(k.height, k.width)
    return RGBDFrame(color.reshape(k.height, k.width, 3), depth, k, T_base_cam)


def box_scene(seed: int = 0, *, views: int = 1) -> list[RGBDFrame]:
    """One or two views (overhead, oblique) of a random box scene."""
    boxes = random_boxes(seed)
    poses = [overhead_pose(), oblique_pose()][:views]
    return [render_frame(boxes, pose) for pose in poses]
