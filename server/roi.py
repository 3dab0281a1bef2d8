"""Regions of interest: the image pixels of each view that may reach the heightmap.

A cell's camera often sees things that are not the scene - the robot's own base, a bin wall, a fixture -
and the heightmap would show them as objects. A view's ``roi`` keeps only the pixels inside a polygon,
or those a mask image marks; the rest get invalid depth before the heightmap is built.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from server.decode import InputError, UploadedPart, decode_mask
from server.schemas import ViewIn

# Sub-pixel bits for the polygon's vertices (cv2.fillPoly's shift): vertices are not rounded to pixels.
_SHIFT = 4
# How far outside the image (in image sizes) a polygon's vertex may lie.
_REACH = 4


def region_masks(views: Sequence[ViewIn], masks: Sequence[UploadedPart]) -> list[NDArray[np.bool_] | None]:
    """Per view, the pixels its region of interest keeps, or None where it has none.

    Args:
        views: the request's views.
        masks: the ``roi`` parts, one per view whose ``roi`` is ``"mask"``, in view order.

    Raises:
        InputError: if the number of ``roi`` parts differs from the views that ask for one, or a mask does
            not decode to its view's image size.
    """
    wanted = [i for i, view in enumerate(views) if view.roi == "mask"]
    if len(masks) != len(wanted):
        raise InputError(
            f"got {len(masks)} roi part(s) but {len(wanted)} view(s) with roi 'mask': send one 8-bit grey "
            "PNG"
            " per such view, in view order"
        )
    by_view = dict(zip(wanted, masks, strict=True))
    kept: list[NDArray[np.bool_] | None] = []
    for index, view in enumerate(views):
        size = (view.intrinsics.width, view.intrinsics.height)
        if view.roi is None:
            kept.append(None)
        elif view.roi == "mask":
            kept.append(decode_mask(by_view[index], expected=size, label=f"roi part for view {index}"))
        else:
            _check_near_image(view.roi, size=size, index=index)
            kept.append(polygon_mask(view.roi, size=size))
    return kept


def _check_near_image(points: Sequence[Sequence[float]], *, size: tuple[int, int], index: int) -> None:
    # Vertices may lie outside the image (a polygon cut by its border), but not so far that they are no
    # pixels of it at all (and would overflow OpenCV's fixed-point coordinates).
    reach = _REACH * max(size)
    if np.abs(np.asarray(points, dtype=np.float64)).max() > reach:
        raise InputError(
            f"view {index}: a roi point lies more than {reach} px outside the {size[0]} x {size[1]} image: "
            "give the polygon in this view's colour-image pixels (u, v)"
        )


def polygon_mask(points: Sequence[Sequence[float]], *, size: tuple[int, int]) -> NDArray[np.bool_]:
    """The pixels of a ``size`` (width, height) image that the polygon ``points`` covers, its border
    pixels included (OpenCV's fillPoly at sub-pixel precision; (u, v) with pixel centres at integers)."""
    width, height = size
    mask = np.zeros((height, width), dtype=np.uint8)
    vertices = np.round(np.asarray(points, dtype=np.float64) * (1 << _SHIFT)).astype(np.int32)
    cv2.fillPoly(mask, [vertices.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return mask.astype(bool)
