"""Procedural shape families: thin plates, dominoes, long bars, spheres, cylinders on their side, cups.

Each family is one procedural kind whose dimensions are drawn uniformly from explicit ranges. The
training split ("train") has one set of ranges; the unseen split ("test", the unseen-shape suite
:mod:`adqn.eval.build_unseen`) has ranges that lie outside them in every dimension: thinner plates,
dominoes and bars, longer bars, taller dominoes, smaller spheres, larger cylinders and cups with thinner
walls. So a policy trained on the training families is judged on sizes it has never seen, not on the
same shapes again. Every object keeps some side of at least 12 mm upward in its resting pose (above the
heightmap's 10 mm object threshold) and a narrow side below 75 mm (inside the 85 mm jaws).

PyBullet's own models outside ``random_urdfs`` are not used here, nor anywhere in training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adqn.sim.objects import ObjectKind, ObjectSpec, Split, mass_for_size, spec_extents

Range = tuple[float, float]
Quat = tuple[float, float, float, float]
RGBA = tuple[float, float, float, float]

UPRIGHT: Quat = (0.0, 0.0, 0.0, 1.0)
_HALF = math.sqrt(0.5)
# A quarter turn about x lays a cylinder's axis (its z) along y; about y lays a box's z along x.
ON_SIDE_ABOUT_X: Quat = (_HALF, 0.0, 0.0, _HALF)
ON_SIDE_ABOUT_Y: Quat = (0.0, _HALF, 0.0, _HALF)


@dataclass(frozen=True)
class ShapeFamily:
    """A kind of object and the ranges its dimensions are drawn from in each split.

    Attributes:
        name: the family's name in scenes and reports.
        kind: the procedural kind (see :class:`adqn.sim.objects.ObjectSpec` for its dimensions).
        parameters: what each dimension is, in the kind's order.
        train: (low, high) of each dimension in training (m).
        unseen: (low, high) of each dimension in the unseen-shape suite (m), outside ``train``.
        rests: orientations it is dropped in, each turned by a random yaw; empty: any orientation.
    """

    name: str
    kind: ObjectKind
    parameters: tuple[str, ...]
    train: tuple[Range, ...]
    unseen: tuple[Range, ...]
    rests: tuple[Quat, ...] = ()

    def ranges(self, split: Split) -> tuple[Range, ...]:
        """The dimension ranges of ``split`` ("test" is the unseen split)."""
        return self.train if split == "train" else self.unseen

    def contains(self, spec: ObjectSpec, split: Split) -> bool:
        """Whether ``spec`` is one of this family's objects in ``split`` (its dimensions in the ranges)."""
        if spec.kind != self.kind or spec.scale != 1.0 or len(spec.dimensions) != len(self.parameters):
            return False
        ranges = self.ranges(split)
        return all(low <= d <= high for d, (low, high) in zip(spec.dimensions, ranges, strict=True))

    def draw(self, rng: np.random.Generator, split: Split, rgba: RGBA) -> FamilyObject:
        """One object of the family with dimensions drawn uniformly from ``split``'s ranges."""
        dimensions = tuple(float(rng.uniform(low, high)) for low, high in self.ranges(split))
        rest = self.rests[int(rng.integers(len(self.rests)))] if self.rests else None
        spec = ObjectSpec(kind=self.kind, dimensions=dimensions, rgba=rgba)
        spec = spec.model_copy(update={"mass": mass_for_size(spec_extents(spec))})
        return FamilyObject(family=self.name, spec=spec, rest=rest)


@dataclass(frozen=True)
class FamilyObject:
    """A drawn object: its family, its spec, and the orientation it is dropped in (None: any)."""

    family: str
    spec: ObjectSpec
    rest: Quat | None


FAMILIES: tuple[ShapeFamily, ...] = (
    ShapeFamily(
        "plate",
        "box",
        ("length", "width", "thickness"),
        train=((0.050, 0.080), (0.030, 0.050), (0.016, 0.026)),
        unseen=((0.085, 0.100), (0.052, 0.065), (0.012, 0.014)),
        rests=(UPRIGHT,),
    ),
    ShapeFamily(
        "domino",
        "box",
        ("thickness", "width", "height"),
        train=((0.016, 0.024), (0.024, 0.036), (0.045, 0.060)),
        unseen=((0.012, 0.014), (0.038, 0.046), (0.065, 0.080)),
        rests=(UPRIGHT, ON_SIDE_ABOUT_Y),  # standing on its end, or lying on its face
    ),
    ShapeFamily(
        "bar",
        "box",
        ("length", "width", "height"),
        train=((0.100, 0.140), (0.016, 0.028), (0.016, 0.028)),
        unseen=((0.150, 0.180), (0.012, 0.014), (0.012, 0.014)),
        rests=(UPRIGHT,),
    ),
    ShapeFamily("sphere", "sphere", ("radius",), train=((0.014, 0.028),), unseen=((0.009, 0.012),)),
    ShapeFamily(
        "cylinder-on-side",
        "cylinder",
        ("radius", "length"),
        train=((0.012, 0.022), (0.050, 0.090)),
        unseen=((0.026, 0.034), (0.095, 0.120)),
        rests=(ON_SIDE_ABOUT_X,),
    ),
    ShapeFamily(
        "cup",
        "cup",
        ("width", "depth", "height", "wall"),
        train=((0.040, 0.055), (0.040, 0.055), (0.040, 0.060), (0.004, 0.006)),
        unseen=((0.060, 0.070), (0.060, 0.070), (0.065, 0.080), (0.0025, 0.0035)),
        rests=(UPRIGHT,),
    ),
    ShapeFamily(
        "open-box",
        "cup",
        ("width", "depth", "height", "wall"),
        train=((0.055, 0.070), (0.045, 0.060), (0.018, 0.028), (0.004, 0.006)),
        unseen=((0.072, 0.080), (0.062, 0.070), (0.012, 0.016), (0.0025, 0.0035)),
        rests=(UPRIGHT,),
    ),
)


def draw_family_object(rng: np.random.Generator, split: Split, rgba: RGBA) -> FamilyObject:
    """An object of a family drawn uniformly, its dimensions from ``split``'s ranges."""
    return FAMILIES[int(rng.integers(len(FAMILIES)))].draw(rng, split, rgba)


def family_of(spec: ObjectSpec, split: Split) -> str | None:
    """The name of the family whose ``split`` ranges hold ``spec``, or None if none does."""
    return next((family.name for family in FAMILIES if family.contains(spec, split)), None)
