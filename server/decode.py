"""Turning the parts of a grasp request into RGB-D frames, refusing bad input with a message that says why.

Nothing here chooses HTTP status codes; the app maps these exceptions at its edge.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from hardware.transforms import Matrix4
from hardware.types import CameraIntrinsics, RGBDFrame
from server.schemas import GraspRequestMeta, ViewIn

COLOR_TYPES = ("image/png", "image/jpeg")
DEPTH_TYPES = ("image/png", "application/x-npy")
# Parts without a specific type (curl sends .npy as octet-stream) are recognised by their first bytes.
GENERIC_TYPES = ("", "application/octet-stream")
_ALIASES = {"image/jpg": "image/jpeg", "image/pjpeg": "image/jpeg", "application/npy": "application/x-npy"}
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_MAGIC = {_PNG_MAGIC: "image/png", b"\xff\xd8\xff": "image/jpeg", b"\x93NUMPY": "application/x-npy"}


class InputError(ValueError):
    """The request's content cannot be used; the message says what to fix."""


class UnsupportedMediaTypeError(InputError):
    """A request or a part has a content type the server does not accept."""


class MissingCalibrationError(InputError):
    """A view gives only the flange pose but the server has no hand-eye calibration (raised by
    :mod:`server.cameras`)."""


@dataclass(frozen=True)
class UploadedPart:
    """One file part of a multipart request."""

    name: str
    data: bytes
    content_type: str | None


def build_frames(
    meta: GraspRequestMeta,
    colors: Sequence[UploadedPart],
    depths: Sequence[UploadedPart],
    *,
    poses: Sequence[Matrix4],
    keep: Sequence[NDArray[np.bool_] | None] | None = None,
) -> list[RGBDFrame]:
    """Decode every view of a request into an RGB-D frame in the base frame.

    Args:
        meta: the parsed ``meta`` part.
        colors: the ``color`` parts, one per view, in order.
        depths: the ``depth`` parts, one per view, in order.
        poses: T_base_cam of each view (:meth:`server.cameras.CameraCalibrations.camera_pose`).
        keep: per view, the image pixels of its region of interest (:mod:`server.roi`), or None for all;
            depth outside it is marked invalid, so those pixels never reach the heightmap.

    Returns:
        One frame per view, named after the camera it names (``view<i>`` otherwise).

    Raises:
        InputError: (or a subclass) naming the view and what is wrong with it.
    """
    views = meta.view_list()
    if not len(colors) == len(depths) == len(views):
        raise InputError(
            f"got {len(colors)} color part(s), {len(depths)} depth part(s) and {len(views)} view(s) in meta: "
            "send one color, one depth and one meta view per camera, in the same order"
        )
    keeps = list(keep) if keep is not None else [None] * len(views)
    return [
        _frame(view, color, depth, index=i, T_base_cam=pose, keep=roi)
        for i, (view, color, depth, pose, roi) in enumerate(
            zip(views, colors, depths, poses, keeps, strict=True)
        )
    ]


def _frame(
    view: ViewIn,
    color: UploadedPart,
    depth: UploadedPart,
    *,
    index: int,
    T_base_cam: Matrix4,
    keep: NDArray[np.bool_] | None,
) -> RGBDFrame:
    k = view.intrinsics
    intrinsics = CameraIntrinsics(width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy)
    color_image = decode_color(color, expected=(k.width, k.height), label=f"color part {index}")
    depth_image = decode_depth(
        depth, expected=(k.width, k.height), depth_scale=view.depth_scale, label=f"depth part {index}"
    )
    if keep is not None:
        depth_image = np.where(keep, depth_image, np.float32(0.0))
    try:
        return RGBDFrame(
            color_image, depth_image, intrinsics, T_base_cam, camera=view.camera or f"view{index}"
        )
    except ValueError as error:
        raise InputError(f"view {index}: {error}") from error


def is_png(part: UploadedPart) -> bool:
    """Whether a part's bytes are a PNG (a depth part then carries units of its view's depth_scale)."""
    return part.data.startswith(_PNG_MAGIC)


def decode_mask(part: UploadedPart, *, expected: tuple[int, int], label: str) -> NDArray[np.bool_]:
    """A region-of-interest mask from an 8-bit grey PNG of size ``expected`` (width, height): non-zero
    pixels are kept."""
    _media_type(part, ("image/png",), label=label)
    header = _png_header(part.data)
    if header is None or header.color_layout() != "8-bit grey":
        layout = "damaged" if header is None else header.color_layout()
        raise InputError(f"{label} must be an 8-bit grey PNG (non-zero: keep), got {layout}")
    if (header.width, header.height) != expected:
        raise InputError(
            f"{label} is {header.width} x {header.height} but its view's image is "
            f"{expected[0]} x {expected[1]}"
        )
    mask = cv2.imdecode(np.frombuffer(part.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if mask is None or mask.shape != (expected[1], expected[0]):
        raise InputError(f"{label} could not be decoded as PNG: the file is damaged or truncated")
    return np.asarray(mask > 0)


def decode_color(part: UploadedPart, *, expected: tuple[int, int], label: str) -> NDArray[np.uint8]:
    """An 8-bit RGB image from PNG or JPEG bytes whose size must be ``expected`` (width, height).

    The size is read from the file header first, so a small file claiming a huge image is refused before
    it is decompressed.
    """
    kind = _media_type(part, COLOR_TYPES, label=label)
    header = _png_header(part.data) if kind == "image/png" else _jpeg_header(part.data)
    if header is None:
        raise InputError(f"{label} could not be decoded as {kind}: send an 8-bit RGB PNG or a JPEG")
    size, layout = (header.width, header.height), header.color_layout()
    if layout not in ("8-bit RGB", "8-bit RGBA"):
        raise InputError(f"{label} is a {layout} {kind[6:].upper()}: colour must be 8-bit RGB or RGBA")
    if size != expected:
        raise InputError(
            f"{label} is {size[0]} x {size[1]} but the intrinsics say {expected[0]} x {expected[1]}: "
            "send the intrinsics of this image (scale fx, fy, cx, cy if it was resized)"
        )
    bgr = cv2.imdecode(np.frombuffer(part.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape[:2] != (expected[1], expected[0]):
        raise InputError(f"{label} could not be decoded as {kind}: the file is damaged or truncated")
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def decode_depth(
    part: UploadedPart, *, expected: tuple[int, int], depth_scale: float, label: str
) -> NDArray[np.float32]:
    """Depth in metres from a 16-bit PNG (times ``depth_scale``) or an .npy of float metres.

    The depth must be aligned to the colour image, so its size must be ``expected`` (width, height).
    0 and NaN mark invalid pixels; infinite or negative depths are refused.
    """
    kind = _media_type(part, DEPTH_TYPES, label=label)
    mismatch = (
        f"{label} is {{}} x {{}} but the colour image is {expected[0]} x {expected[1]}: "
        "align depth to colour before sending"
    )
    if kind == "image/png":
        header = _png_header(part.data)
        if header is None:
            raise InputError(f"{label} could not be decoded as PNG: the header is damaged")
        if (header.width, header.height) != expected:
            raise InputError(mismatch.format(header.width, header.height))
        if header.color_layout() != "16-bit grey":
            raise InputError(
                f"{label} must be a 16-bit single-channel PNG (got {header.color_layout()}): send raw sensor "
                "units with depth_scale, or an .npy of float32 metres"
            )
        raw = cv2.imdecode(np.frombuffer(part.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise InputError(f"{label} could not be decoded as PNG: the file is damaged or truncated")
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise InputError(
                f"{label} must be a 16-bit single-channel PNG (got {raw.dtype}, shape {raw.shape}): "
                "send raw sensor units with depth_scale, or an .npy of float32 metres"
            )
        return raw.astype(np.float32) * np.float32(depth_scale)
    depth = _read_npy(part.data, label=label, mismatch=mismatch, expected=expected).astype(np.float32)
    finite = depth[~np.isnan(depth)]
    if np.isinf(finite).any() or (finite < 0).any():
        raise InputError(f"{label} has infinite or negative depths: mark invalid pixels with 0 or NaN")
    return depth


def _read_npy(data: bytes, *, label: str, mismatch: str, expected: tuple[int, int]) -> NDArray[np.floating]:
    # Check the header before reading: numpy allocates whatever shape a header claims.
    stream = io.BytesIO(data)
    try:
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
        else:
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
    except (ValueError, OSError, EOFError) as error:
        raise InputError(f"{label} could not be read as .npy: {error}") from error
    if len(shape) != 2 or dtype.kind != "f" or dtype.itemsize != 4:
        raise InputError(f"{label} must be a 2-D float32 array of metres, got {dtype} {shape}")
    if shape != (expected[1], expected[0]):
        raise InputError(mismatch.format(shape[1], shape[0]))
    payload = memoryview(data)[stream.tell() :]
    if len(payload) != shape[0] * shape[1] * dtype.itemsize:
        raise InputError(f"{label} is truncated: the header promises {shape} {dtype}")
    array = np.frombuffer(payload, dtype=dtype).reshape(shape, order="F" if fortran else "C")
    return array


def _media_type(part: UploadedPart, accepted: tuple[str, ...], *, label: str) -> str:
    declared = (part.content_type or "").split(";")[0].strip().lower()
    declared = _ALIASES.get(declared, declared)
    if declared not in accepted and declared not in GENERIC_TYPES:
        raise UnsupportedMediaTypeError(
            f"{label} has content type {declared!r}; send one of {', '.join(accepted)}"
        )
    sniffed = next((kind for magic, kind in _MAGIC.items() if part.data.startswith(magic)), None)
    if sniffed is None or sniffed not in accepted:
        raise InputError(f"{label} is not a {' or '.join(accepted)} file (its first bytes do not match)")
    if declared not in GENERIC_TYPES and declared != sniffed:
        raise InputError(f"{label} is declared {declared} but its bytes are {sniffed}")
    return sniffed


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says, read before decoding: size, bits per sample, channels."""

    width: int
    height: int
    bits: int
    channels: int

    def color_layout(self) -> str:
        """E.g. ``8-bit RGB``, ``16-bit grey``, ``8-bit palette``."""
        names = {1: "grey", 2: "grey + alpha", 3: "RGB", 4: "RGBA", 0: "palette"}
        return f"{self.bits}-bit {names.get(self.channels, f'{self.channels}-channel')}"


# PNG colour type -> channels (0: palette, whose samples are indices, not colours).
_PNG_CHANNELS = {0: 1, 2: 3, 3: 0, 4: 2, 6: 4}


def _png_header(data: bytes) -> ImageHeader | None:
    # The IHDR chunk always comes first: 8-byte signature, 4-byte length, b"IHDR", width, height, bit
    # depth, colour type.
    if len(data) < 26 or data[12:16] != b"IHDR" or data[25] not in _PNG_CHANNELS:
        return None
    width, height = struct.unpack(">II", data[16:24])
    return ImageHeader(int(width), int(height), bits=data[24], channels=_PNG_CHANNELS[data[25]])


def _jpeg_header(data: bytes) -> ImageHeader | None:
    # Walk the marker segments to the first start-of-frame: precision, height, width, components.
    pos = 2
    while pos + 10 <= len(data):
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:
            pos += 1
            continue
        length = struct.unpack(">H", data[pos + 2 : pos + 4])[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            height, width = struct.unpack(">HH", data[pos + 5 : pos + 9])
            return ImageHeader(int(width), int(height), bits=data[pos + 4], channels=data[pos + 9])
        pos += 2 + length
    return None
