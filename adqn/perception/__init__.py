"""Perception: RGB-D frames -> fused point cloud -> colour and depth heightmaps on the workspace grid."""

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import (
    COLOR_MEAN,
    COLOR_STD,
    DEPTH_MEAN,
    DEPTH_STD,
    Heightmaps,
    input_normalization,
    make_heightmaps,
)
from adqn.perception.pointcloud import PointCloud, frame_to_points, fuse_frames

__all__ = [
    "COLOR_MEAN",
    "COLOR_STD",
    "DEPTH_MEAN",
    "DEPTH_STD",
    "HeightmapSpec",
    "Heightmaps",
    "PointCloud",
    "frame_to_points",
    "fuse_frames",
    "input_normalization",
    "make_heightmaps",
]
