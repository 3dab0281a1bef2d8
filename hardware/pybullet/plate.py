"""A flat textured plate in the simulated world: calibration targets, printed markers.

PyBullet maps textures through a mesh's UV coordinates, so the plate is a two-triangle OBJ quad with UVs,
written with its PNG texture to a temporary folder and loaded as a static visual-and-collision body.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pybullet as p
from numpy.typing import NDArray

from hardware.transforms import Matrix4, matrix_to_pose

PLATE_THICKNESS = 0.002  # m, the collision box under the printed face


def _quad_obj(width: float, height: float) -> str:
    # Plate frame: origin at the centre of the printed face, x along image columns, y along image rows
    # (down the image), so z = x cross y points into the plate, away from a viewer: the convention of a
    # calibration board's frame. The face sits at z = 0 and faces -z.
    hw, hh = width / 2, height / 2
    return "\n".join(
        [
            f"v {-hw} {-hh} 0",
            f"v {hw} {-hh} 0",
            f"v {hw} {hh} 0",
            f"v {-hw} {hh} 0",
            # Image row 0 (v = 1 in OBJ convention) lies at y = -hh.
            "vt 0 1",
            "vt 1 1",
            "vt 1 0",
            "vt 0 0",
            "vn 0 0 -1",
            # Counter-clockwise seen from -z, the side the face looks to.
            "f 1/1/1 3/3/1 2/2/1",
            "f 1/1/1 4/4/1 3/3/1",
            "",
        ]
    )


def add_textured_plate(
    client_id: int, image: NDArray[np.uint8], *, width: float, height: float, T_world_plate: Matrix4
) -> int:
    """Add a static plate showing ``image`` (RGB or grey) over ``width`` x ``height`` metres.

    Args:
        client_id: PyBullet client.
        image: the printed picture; its columns run along the plate's x axis, its rows along y.
        width: extent along x (m).
        height: extent along y (m).
        T_world_plate: pose of the plate frame (centre of the printed face; z points into the plate, so a
            plate lying face up on a table has z pointing down).

    Returns:
        The plate's body id.

    Raises:
        ValueError: on a non-positive size or an empty image.
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"plate size must be positive, got {width} x {height} m")
    if image.size == 0:
        raise ValueError("the plate image is empty")
    folder = Path(tempfile.mkdtemp(prefix="adqn-plate-"))
    rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    texture_path = folder / "texture.png"
    cv2.imwrite(str(texture_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    mesh_path = folder / "plate.obj"
    mesh_path.write_text(_quad_obj(width, height))
    visual = p.createVisualShape(p.GEOM_MESH, fileName=str(mesh_path), physicsClientId=client_id)
    collision = p.createCollisionShape(
        p.GEOM_BOX,
        halfExtents=[width / 2, height / 2, PLATE_THICKNESS / 2],
        collisionFramePosition=[0, 0, PLATE_THICKNESS / 2],
        physicsClientId=client_id,
    )
    position, quat = matrix_to_pose(T_world_plate)
    body = p.createMultiBody(
        0.0, collision, visual, position.tolist(), quat.tolist(), physicsClientId=client_id
    )
    texture = p.loadTexture(str(texture_path), physicsClientId=client_id)
    p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client_id)
    return int(body)
