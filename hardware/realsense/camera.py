"""An Intel RealSense D435 as an RGBDCamera: colour + depth aligned to colour, in metres.

Depth runs through Intel's post-processing chain in the recommended order (decimation -> depth to
disparity -> spatial -> temporal -> disparity to depth -> hole filling) before it is aligned to the
colour stream, so the frame uses the colour intrinsics read from the device.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from pydantic import Field

from hardware.config import StrictModel
from hardware.errors import ConnectionLostError, DeviceNotConnectedError, HardwareError
from hardware.interfaces import Arm, Clock, RGBDCamera, WallClock
from hardware.realsense import load_pyrealsense2
from hardware.transforms import Matrix4, rigidity_error
from hardware.types import CameraIntrinsics, RGBDFrame

logger = logging.getLogger(__name__)

PoseSource = Callable[[], Matrix4]


class PostProcessing(StrictModel):
    """Which of Intel's depth filters run (the order is fixed) and their main options."""

    decimation: int = Field(default=1, ge=1, le=8, description="1 turns decimation off")
    spatial: bool = True
    temporal: bool = Field(default=False, description="smears moving scenes; needs frames_per_capture > 1")
    hole_filling: bool = True
    spatial_magnitude: int = Field(default=2, ge=1, le=5)
    spatial_alpha: float = Field(default=0.5, ge=0.25, le=1.0)
    spatial_delta: float = Field(default=20.0, ge=1.0, le=50.0)
    temporal_alpha: float = Field(default=0.4, ge=0.0, le=1.0)
    temporal_delta: float = Field(default=20.0, ge=1.0, le=100.0)
    hole_filling_mode: int = Field(
        default=1, ge=0, le=2, description="0 fill from left, 1 farthest, 2 nearest"
    )


class RealSenseConfig(StrictModel):
    """One D435, found by serial number; ``name`` matches a camera mount in the cell config."""

    name: str = Field(min_length=1)
    serial: str = Field(min_length=1)
    width: int = Field(default=640, gt=0)
    height: int = Field(default=480, gt=0)
    depth_width: int = Field(default=848, gt=0, description="848 x 480 is Intel's best D435 depth mode")
    depth_height: int = Field(default=480, gt=0)
    fps: int = Field(default=30, gt=0)
    frame_timeout: float = Field(default=5.0, gt=0.0, description="s to wait for one frameset")
    reconnect_attempts: int = Field(default=2, ge=0)
    warmup_frames: int = Field(default=15, ge=0, description="framesets dropped after start (auto exposure)")
    frames_per_capture: int = Field(default=1, ge=1, description="framesets filtered per capture; last kept")
    post_processing: PostProcessing = PostProcessing()


def fixed_mount(T_base_cam: Matrix4) -> PoseSource:
    """Pose source of a camera fixed in the cell."""
    problem = rigidity_error(T_base_cam)
    if problem is not None:
        raise ValueError(f"T_base_cam is not a rigid transform: {problem}")
    T = np.array(T_base_cam, dtype=np.float64)
    return lambda: T.copy()


def flange_mount(arm: Arm, T_flange_cam: Matrix4) -> PoseSource:
    """Pose source of a camera on the flange: the arm's measured flange pose at capture @ T_flange_cam."""
    problem = rigidity_error(T_flange_cam)
    if problem is not None:
        raise ValueError(f"T_flange_cam is not a rigid transform: {problem}")
    T = np.array(T_flange_cam, dtype=np.float64)
    return lambda: arm.flange_pose() @ T


# librealsense's name for the direction its polynomial runs -> calibration.lens's; its plain Brown-Conrady
# maps an ideal point to the image, as OpenCV's model does. Other names (ftheta, kannala_brandt4) pass
# through, and the calibration refuses them by name.
_LENS_MODELS = {"brown_conrady": "opencv", "inverse_brown_conrady": "inverse_brown_conrady"}


def distortion_model_name(intrinsics: Any) -> str | None:
    """The lens model of librealsense ``rs2_intrinsics`` in calibration.lens's names; None for ``none``
    (a pinhole stream, whose coefficients mean nothing) or an intrinsics without a model."""
    model = getattr(intrinsics, "model", None)
    if model is None:
        return None
    name = str(getattr(model, "name", None) or str(model).rsplit(".", 1)[-1])
    return None if name == "none" else _LENS_MODELS.get(name, name)


class RealSenseCamera(RGBDCamera):
    """A D435 through pyrealsense2.

    Args:
        config: serial number, stream modes, filters and timeouts.
        T_base_cam: called at each capture for the camera pose (:func:`fixed_mount`, :func:`flange_mount`).
        clock: stamps frames on the cell's clock (wall time by default).

    Raises:
        MissingExtraError: if pyrealsense2 is not installed.
    """

    def __init__(
        self, config: RealSenseConfig, *, T_base_cam: PoseSource, clock: Clock | None = None
    ) -> None:
        self.config = config
        self.rs = load_pyrealsense2()
        self._pose_source = T_base_cam
        self.clock = clock or WallClock()
        self._pipeline: Any = None
        self._rs_config: Any = None
        self._intrinsics: CameraIntrinsics | None = None
        self.depth_scale = 0.0
        self.distortion: list[float] = []
        self.distortion_model: str | None = None  # calibration.lens names: opencv, inverse_brown_conrady

    @property
    def name(self) -> str:
        """Camera name in the cell configuration."""
        return self.config.name

    @property
    def is_connected(self) -> bool:
        """Whether the pipeline is streaming."""
        return self._pipeline is not None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Colour-stream intrinsics read from the device (depth is aligned to colour)."""
        if self._intrinsics is None:
            raise DeviceNotConnectedError(f"camera {self.name!r} is not connected; call connect() first")
        return self._intrinsics

    def connect(self) -> None:
        """Find the device by serial, start colour and depth, read intrinsics and the depth scale.

        Raises:
            ConnectionLostError: if no device has the configured serial or the streams do not start.
        """
        if self.is_connected:
            return
        rs, cfg = self.rs, self.config
        found = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if cfg.serial not in found:
            raise ConnectionLostError(
                f"no RealSense with serial {cfg.serial!r} for camera {self.name!r}; "
                f"connected: {found or 'none'}"
            )
        self._rs_config = rs.config()
        self._rs_config.enable_device(cfg.serial)
        self._rs_config.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        self._rs_config.enable_stream(
            rs.stream.depth, cfg.depth_width, cfg.depth_height, rs.format.z16, cfg.fps
        )
        self._start()
        for _ in range(cfg.warmup_frames):
            self._wait_for_frames()

    def _start(self) -> None:
        rs = self.rs
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(self._rs_config)
        except Exception as err:
            raise ConnectionLostError(
                f"camera {self.name!r} ({self.config.serial}) did not start: {err}"
            ) from err
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self._intrinsics = CameraIntrinsics(
            width=int(intr.width), height=int(intr.height), fx=intr.fx, fy=intr.fy, cx=intr.ppx, cy=intr.ppy
        )
        self.distortion_model = distortion_model_name(intr)
        self.distortion = [0.0] * 5 if self.distortion_model is None else [float(c) for c in intr.coeffs]
        if any(abs(c) > 1e-6 for c in self.distortion):
            logger.warning(
                "camera %s reports %s distortion %s: hand-eye calibration undistorts its corners with it; "
                "heightmaps project depth with the pinhole intrinsics",
                self.name,
                self.distortion_model,
                intr.coeffs,
            )
        self.depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        if not self.depth_scale > 0:
            raise HardwareError(f"camera {self.name!r} reported a depth scale of {self.depth_scale}")
        self._align = rs.align(rs.stream.color)
        self._pipeline = pipeline

    def disconnect(self) -> None:
        """Stop the streams (idempotent)."""
        if self._pipeline is not None:
            pipeline, self._pipeline = self._pipeline, None
            try:
                pipeline.stop()
            except Exception as err:  # an unplugged device cannot be stopped; it is gone either way
                logger.warning("stopping camera %s failed: %s", self.name, err)

    def capture(self) -> RGBDFrame:
        """One aligned frame with depth in metres and T_base_cam at capture time.

        Raises:
            DeviceNotConnectedError: before connect().
            ConnectionLostError: if frames stop arriving and reconnecting does not help.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError(f"camera {self.name!r} is not connected; call connect() first")
        chain = self._filter_chain()  # built per capture so the temporal filter never mixes two views
        frames = None
        for _ in range(self.config.frames_per_capture):
            frames = self._wait_for_frames()
            for block in chain:
                frames = block.process(frames).as_frameset()
        aligned = self._align.process(frames)
        depth_frame, color_frame = aligned.get_depth_frame(), aligned.get_color_frame()
        if not depth_frame or not color_frame:
            raise HardwareError(f"camera {self.name!r} delivered a frameset without colour or depth")
        stamp = self.clock.now()
        depth = np.asanyarray(depth_frame.get_data()).astype(np.float32) * np.float32(self.depth_scale)
        color = np.ascontiguousarray(np.asanyarray(color_frame.get_data()), dtype=np.uint8)
        return RGBDFrame(
            color=color,
            depth=depth,
            intrinsics=self.intrinsics,
            T_base_cam=self._pose_source(),
            stamp=stamp,
            camera=self.name,
        )

    def _wait_for_frames(self) -> Any:
        timeout_ms = round(self.config.frame_timeout * 1000)
        for _ in range(self.config.reconnect_attempts):
            try:
                return self._pipeline.wait_for_frames(timeout_ms)
            except RuntimeError as err:
                logger.warning("camera %s timed out (%s); restarting its pipeline", self.name, err)
                self._restart()
        try:
            return self._pipeline.wait_for_frames(timeout_ms)
        except RuntimeError as err:
            self.disconnect()
            raise ConnectionLostError(
                f"camera {self.name!r} delivered no frame within {self.config.frame_timeout} s after "
                f"{self.config.reconnect_attempts} restart(s): {err}. Check the USB 3 cable and the serial"
            ) from err

    def _restart(self) -> None:
        pipeline, self._pipeline = self._pipeline, None
        try:
            pipeline.stop()
        except Exception as err:
            logger.warning("stopping camera %s before a restart failed: %s", self.name, err)
        self._start()

    def _filter_chain(self) -> list[Any]:
        rs, pp = self.rs, self.config.post_processing
        chain: list[Any] = []
        if pp.decimation > 1:
            chain.append(_with_options(rs.decimation_filter(), {rs.option.filter_magnitude: pp.decimation}))
        if pp.spatial or pp.temporal:
            chain.append(rs.disparity_transform(True))
        if pp.spatial:
            options = {
                rs.option.filter_magnitude: pp.spatial_magnitude,
                rs.option.filter_smooth_alpha: pp.spatial_alpha,
                rs.option.filter_smooth_delta: pp.spatial_delta,
            }
            chain.append(_with_options(rs.spatial_filter(), options))
        if pp.temporal:
            options = {
                rs.option.filter_smooth_alpha: pp.temporal_alpha,
                rs.option.filter_smooth_delta: pp.temporal_delta,
            }
            chain.append(_with_options(rs.temporal_filter(), options))
        if pp.spatial or pp.temporal:
            chain.append(rs.disparity_transform(False))
        if pp.hole_filling:
            chain.append(
                _with_options(rs.hole_filling_filter(), {rs.option.holes_fill: pp.hole_filling_mode})
            )
        return chain


def _with_options(block: Any, options: dict[Any, float]) -> Any:
    for option, value in options.items():
        block.set_option(option, float(value))
    return block
