"""Import VPG's hard test cases (Zeng et al. 2018) as scenes on our table.

Each line of a case file is ``MESH r g b x y z alpha beta gamma``: a toy-block mesh, its colour, its
position in VPG's robot frame and V-REP Euler angles composed as Rx(alpha) Ry(beta) Rz(gamma)
(intrinsic x-y-z, scipy's ``"XYZ"``). VPG's workspace is x in [-0.724, -0.276], y in [-0.224, 0.224]
with the table top at z = 0; ours is the same size but centred elsewhere, so positions are shifted to
put VPG's workspace centre (-0.5, 0) onto ours. For the default workspace (x in [0.36, 0.808]) the shift
is x + 1.084, y unchanged. Objects VPG parked outside the workspace or far below the table are skipped.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pydantic import ValidationError
from scipy.spatial.transform import Rotation

from adqn.sim.objects import (
    ObjectSpec,
    SceneError,
    mass_for_size,
    mesh_path,
    obj_vertices,
    spec_extents,
    vpg_block,
)
from adqn.sim.scene import Scene, SceneObject, describe_errors, validated
from hardware.config import Workspace

VPG_WORKSPACE_CENTER = (-0.5, 0.0)

# V-REP re-frames an imported mesh: the shape's frame sits at the centre of its bounding box, with axes
# along the block's edges in an order of V-REP's choosing, so VPG's poses are poses of that frame, not of
# the OBJ's. Rows: the V-REP frame's x, y, z axes in OBJ coordinates. Block 2 is stored turned 15.39 deg
# about its x axis in the OBJ file. Found by fitting all 52 in-workspace blocks of the 11 cases: with
# these frames no two blocks overlap and every block lies on the table or on another block (with the
# OBJ frames, pairs interpenetrate by up to 65 cm^3 and some blocks sink 24 mm into the table). Block 3
# lies in no case's workspace, so its frame is unverified (taken as the OBJ's).
_TILT = 0.26865
VPG_FRAME_AXES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "0": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    "1": ((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
    "2": ((1, 0, 0), (0, math.cos(_TILT), math.sin(_TILT)), (0, -math.sin(_TILT), math.cos(_TILT))),
    "3": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "4": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "6": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "7": ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    "8": ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
}
# VPG parks unused objects hundreds of metres below the table; anything this far down is not in the case.
PARKED_BELOW = 0.05
VPG_FRICTION = 0.8


def obj_pose_from_vrep(
    mesh: str, position: NDArray[np.float64], rotation: Rotation
) -> tuple[NDArray[np.float64], Rotation]:
    """Pose of a block's OBJ frame given the pose of its V-REP shape frame."""
    R_vrep_obj = np.array(VPG_FRAME_AXES[mesh], dtype=np.float64)
    local = obj_vertices(mesh_path(vpg_block(mesh))) @ R_vrep_obj.T
    origin_in_vrep = -(local.max(axis=0) + local.min(axis=0)) / 2  # the OBJ origin, seen from the box centre
    return position + rotation.apply(origin_in_vrep), rotation * Rotation.from_matrix(R_vrep_obj)


def vpg_shift(workspace: Workspace) -> tuple[float, float]:
    """The (x, y) offset that moves VPG's workspace centre onto ``workspace``'s centre."""
    centre = workspace.center
    return float(centre[0] - VPG_WORKSPACE_CENTER[0]), float(centre[1] - VPG_WORKSPACE_CENTER[1])


def import_vpg_case(
    path: str | Path, *, workspace: Workspace | None = None, table_height: float = 0.0
) -> Scene:
    """Read one VPG test-case file as a Scene of the blocks that lie in the workspace.

    Args:
        path: a ``test-10-obj-NN.txt`` file.
        workspace: our workspace (the cell default if None); VPG's is mapped onto its centre.
        table_height: our table-top height; VPG's table top (z = 0) maps onto it.

    Returns:
        A "test" scene named after the file, with VPG's poses converted to the blocks' OBJ frames; the
        blocks rest as they are (they move less than 1 mm when settled).

    Raises:
        SceneError: if the file is missing, a line is malformed (its number is named), or a mesh is not
            one of VPG's blocks.
    """
    source = Path(path)
    if not source.is_file():
        raise SceneError(f"VPG test case not found: {source}")
    workspace = workspace or Workspace()
    dx, dy = vpg_shift(workspace)
    objects: list[SceneObject] = []
    for number, line in enumerate(source.read_text().splitlines(), start=1):
        if line.strip():
            placed = _case_object(line, f"{source}:{number}", workspace, (dx, dy, table_height))
            if placed is not None:
                objects.append(placed)
    data = {
        "name": f"vpg-{source.stem}",
        "split": "test",
        "workspace": workspace,
        "table_height": table_height,
        "objects": objects,
        "metadata": {"source": "VPG hard test case", "file": source.name, "x_shift": dx, "y_shift": dy},
    }
    return validated(data, origin=str(source))


def _case_object(
    line: str, where: str, workspace: Workspace, shift: tuple[float, float, float]
) -> SceneObject | None:
    """One line of a case file as a block in our frame, or None if it lies outside the workspace.

    Args:
        line: ``MESH r g b x y z alpha beta gamma`` (a V-REP shape pose, XYZ Euler angles).
        where: ``file:line`` for the error messages.
        workspace: our workspace.
        shift: what VPG's (x, y, z) gain in our frame (x, y: onto the workspace centre; z: table height).

    Raises:
        SceneError: if the line is malformed or the mesh is not one of VPG's blocks.
    """
    fields = line.split()
    if len(fields) != 10:
        raise SceneError(f"{where}: expected 'MESH r g b x y z alpha beta gamma', got {len(fields)} fields")
    try:
        r, g, b, x, y, z, alpha, beta, gamma = (float(v) for v in fields[1:])
    except ValueError as err:
        raise SceneError(f"{where}: {err}") from err
    if not all(math.isfinite(v) for v in (x, y, z, alpha, beta, gamma)):
        raise SceneError(f"{where}: position and angles must be finite numbers")
    shape_position = np.array([x, y, z]) + np.array(shift)
    if not workspace.contains(shape_position) or z < -PARKED_BELOW:
        return None
    try:
        spec = ObjectSpec(
            kind="mesh", source=vpg_block(fields[0]), rgba=(r, g, b, 1.0), lateral_friction=VPG_FRICTION
        )
    except ValidationError as err:
        raise SceneError(f"{where}: {describe_errors(err)}") from err
    except ValueError as err:
        raise SceneError(f"{where}: {err}") from err
    spec = spec.model_copy(update={"mass": mass_for_size(spec_extents(spec))})
    position, rotation = obj_pose_from_vrep(
        Path(spec.source).stem, shape_position, Rotation.from_euler("XYZ", [alpha, beta, gamma])
    )
    quat = tuple(rotation.as_quat().tolist())  # scipy's quaternions are (x, y, z, w) too
    return SceneObject(spec=spec, position=tuple(position.tolist()), quat_xyzw=quat)


def import_vpg_cases(
    folder: str | Path, *, workspace: Workspace | None = None, table_height: float = 0.0
) -> list[Scene]:
    """All ``test-10-obj-*.txt`` cases of a folder, in name order (see :func:`import_vpg_case`).

    Raises:
        SceneError: if the folder holds no case files.
    """
    files = sorted(Path(folder).glob("test-10-obj-*.txt"))
    if not files:
        raise SceneError(f"no VPG test cases (test-10-obj-*.txt) in {folder}")
    return [import_vpg_case(f, workspace=workspace, table_height=table_height) for f in files]
