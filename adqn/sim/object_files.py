"""Objects a user brings as files: a URDF or a mesh named by path, pinned by its sha256.

A scene names the file relative to the scene file (or absolutely) and records the file's sha256, so a
scene never silently loads another object than the one it was made with. URDFs are loaded with
:func:`load_urdf`, which puts the stored centre-of-mass pose where it belongs: PyBullet's
``loadURDF`` places the *link* frame at the given pose, while a body's base pose (what scenes store,
what ``getBasePositionAndOrientation`` reports) is its centre-of-mass frame.
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import NDArray

Vector = Sequence[float]

# A URDF names its meshes by filename="..."; package:// paths cannot be resolved without ROS.
_MESH_REFERENCE = re.compile(r'filename\s*=\s*"([^"]+)"')


class ObjectFileError(ValueError):
    """An object file is missing, unreadable or not the file the scene recorded."""


def resolve_object_file(name: str, scene_dir: Path | None) -> Path:
    """The absolute path of an object file named in a scene.

    Args:
        name: the path as written: absolute, or relative to the scene file's folder.
        scene_dir: the scene file's folder; None resolves relative paths from the working folder.

    Raises:
        ObjectFileError: if the file does not exist or is neither a ``.urdf`` nor a mesh file.
    """
    path = Path(name).expanduser()
    if not path.is_absolute():
        path = (scene_dir or Path.cwd()) / path
    path = path.resolve()
    if not path.is_file():
        where = f" (relative to {scene_dir})" if scene_dir and not Path(name).is_absolute() else ""
        raise ObjectFileError(f"object file not found: {path}{where}; fix the path in the scene")
    return path


def referenced_files(urdf: Path) -> list[Path]:
    """Mesh files a URDF names, resolved against its folder (the ones that exist)."""
    found = []
    for name in _MESH_REFERENCE.findall(urdf.read_text()):
        path = urdf.parent / name
        if not name.startswith("package://") and path.is_file():
            found.append(path)
    return found


def file_digest(path: Path) -> str:
    """sha256 of an object file and, for a URDF, of the mesh files it names (in the order named)."""
    parts = [path, *(referenced_files(path) if path.suffix.lower() == ".urdf" else [])]
    # Cached by name, modification time and size of every part, so an edited part is hashed again.
    stamps = tuple((str(part), part.stat().st_mtime_ns, part.stat().st_size) for part in parts)
    return _digest(stamps)


@functools.lru_cache(maxsize=256)
def _digest(stamps: tuple[tuple[str, int, int], ...]) -> str:
    hasher = hashlib.sha256()
    for name, _, _ in stamps:
        hasher.update(Path(name).read_bytes())
    return hasher.hexdigest()


def check_digest(path: Path, recorded: str) -> str:
    """The file's sha256, which must equal ``recorded`` unless nothing was recorded yet.

    Raises:
        ObjectFileError: naming the file, both digests and what to do, if the file has changed.
    """
    digest = file_digest(path)
    if recorded and recorded != digest:
        raise ObjectFileError(
            f"object file {path} has changed since the scene was made (sha256 recorded {recorded[:12]}..., "
            f"the file now has {digest[:12]}...): restore the original file, or rebuild the scene or case "
            'folder from the new file (`adqn sim cases`), or delete the object\'s "sha256" field to accept '
            "the file as it is now"
        )
    return digest


def load_urdf(
    client_id: int,
    path: Path,
    position: Vector,
    quat_xyzw: Vector,
    *,
    scale: float,
) -> int:
    """Load a URDF with its centre-of-mass frame (the body's base pose) at the given pose.

    Returns:
        The body id.
    """
    pos, quat = [float(v) for v in position], [float(v) for v in quat_xyzw]
    body = int(p.loadURDF(str(path), pos, quat, globalScaling=scale, physicsClientId=client_id))
    inertial_pos, inertial_quat = p.getDynamicsInfo(body, -1, physicsClientId=client_id)[3:5]
    # Only a body whose inertial origin is off its link origin needs moving; the others keep the exact
    # pose loadURDF gave them (the shipped objects have the two frames equal).
    if any(v != 0.0 for v in inertial_pos) or tuple(inertial_quat) != (0.0, 0.0, 0.0, 1.0):
        p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=client_id)
    return body


@functools.cache
def urdf_file_geometry(path: str, digest: str) -> tuple[NDArray[np.float64], float]:
    """Collision bounding box of a URDF at scale 1 in its centre-of-mass frame.

    Read from PyBullet itself, so it holds for any collision geometry (boxes, spheres, cylinders,
    meshes of any name, several links). PyBullet widens some boxes by a collision margin that does not
    scale (compound shapes get it, single centred ones do not), so the box is read at scales 1 and 2 and
    the difference taken. ``digest`` keys the cache, so an edited file is measured again.

    Returns:
        The box's sides (m) and the height of the centre of mass above its lowest point (m).
    """
    del digest
    client_id = p.connect(p.DIRECT)
    try:
        low1, high1 = _collision_box(client_id, Path(path), 1.0)
        low2, high2 = _collision_box(client_id, Path(path), 2.0)
    finally:
        p.disconnect(physicsClientId=client_id)
    low, high = low2 - low1, high2 - high1
    return high - low, float(-low[2])


def _collision_box(
    client_id: int, path: Path, scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """PyBullet's bounding box of every link of a URDF with its centre of mass at the origin."""
    body = load_urdf(client_id, path, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), scale=scale)
    links = range(-1, p.getNumJoints(body, physicsClientId=client_id))
    boxes = [p.getAABB(body, link, physicsClientId=client_id) for link in links]
    p.removeBody(body, physicsClientId=client_id)
    low = np.min([box[0] for box in boxes], axis=0)
    high = np.max([box[1] for box in boxes], axis=0)
    return np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
