"""A recording stand-in for pyrealsense2: devices, pipeline, align and the post-processing blocks.

The fake D435 sees a flat surface ``scene_depth`` metres away. Depth frames come at the depth stream's
resolution in the device's depth units; ``align(stream.color)`` resamples them onto the colour grid, so a
backend that skips alignment hands out depth of the wrong size. Every processing block appends its name
to the frameset's ``applied`` list, which is how tests read the filter order.
"""

from __future__ import annotations

import enum
import sys
import types
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tests.doubles import CallLog, FakeClock


class stream(enum.Enum):  # noqa: N801 - pyrealsense2's names
    depth = 1
    color = 2


class format(enum.Enum):  # noqa: N801
    z16 = 1
    rgb8 = 2


class option(enum.Enum):  # noqa: N801
    filter_magnitude = 1
    filter_smooth_alpha = 2
    filter_smooth_delta = 3
    holes_fill = 4


class camera_info(enum.Enum):  # noqa: N801
    serial_number = 1
    name = 2  # type: ignore[assignment]  # pyrealsense2 has camera_info.name
    firmware_version = 3


class distortion(enum.Enum):  # noqa: N801
    none = 0
    modified_brown_conrady = 1
    inverse_brown_conrady = 2
    ftheta = 3
    brown_conrady = 4
    kannala_brandt4 = 5


@dataclass
class intrinsics:  # noqa: N801
    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    coeffs: list[float] = field(default_factory=lambda: [0.0] * 5)
    model: distortion = distortion.inverse_brown_conrady  # what a D400 colour stream reports


@dataclass
class VideoFrame:
    data: np.ndarray
    stream: stream
    timestamp: float

    def get_data(self) -> np.ndarray:
        return self.data

    def get_width(self) -> int:
        return int(self.data.shape[1])

    def get_height(self) -> int:
        return int(self.data.shape[0])

    def get_timestamp(self) -> float:
        return self.timestamp

    def __bool__(self) -> bool:
        return True


@dataclass
class Frameset:
    depth: VideoFrame
    color: VideoFrame
    applied: list[str] = field(default_factory=list)

    def get_depth_frame(self) -> VideoFrame:
        return self.depth

    def get_color_frame(self) -> VideoFrame:
        return self.color

    def as_frameset(self) -> Frameset:
        return self


class FakeRealSense:
    """The device side of the fake: connected serials, the scene, injected timeouts and the call log.

    ``module`` is what goes into ``sys.modules["pyrealsense2"]``.
    """

    COLOR = intrinsics(640, 480, 609.5, 608.8, 318.2, 243.1)
    DEPTH = intrinsics(848, 480, 427.3, 427.3, 422.4, 233.8)

    def __init__(self, *, clock: FakeClock, serials: tuple[str, ...] = ("012345678901",)) -> None:
        self.clock = clock
        self.serials = list(serials)
        self.log = CallLog(clock)
        self.depth_scale = 0.000125  # not the 1 mm default: the backend must read it from the device
        self.scene_depth = 0.6
        self.timeouts_left = 0  # the next n wait_for_frames calls time out
        self.fail_start = False
        self.processed: list[list[str]] = []  # the ``applied`` list of every frameset handed to align
        self.module = self._build_module()

    def frameset(self, width: int, height: int) -> Frameset:
        raw = np.full(
            (self.DEPTH.height, self.DEPTH.width), round(self.scene_depth / self.depth_scale), np.uint16
        )
        raw[:, :20] = 0  # the D435's invalid band on the left of the depth image
        ramp = np.linspace(0, 255, width, dtype=np.uint8)
        color = np.stack([np.tile(ramp, (height, 1))] * 3, axis=-1)
        stamp = self.clock.now() * 1000.0
        return Frameset(VideoFrame(raw, stream.depth, stamp), VideoFrame(color, stream.color, stamp))

    def _build_module(self) -> types.ModuleType:
        fake = self

        class Device:
            def __init__(self, serial: str) -> None:
                self.serial = serial

            def get_info(self, info: camera_info) -> str:
                return {camera_info.serial_number: self.serial, camera_info.name: "Intel RealSense D435"}.get(
                    info, "5.16.0.1"
                )

            def first_depth_sensor(self) -> Any:
                return types.SimpleNamespace(get_depth_scale=lambda: fake.depth_scale)

        class context:  # noqa: N801
            def query_devices(self) -> list[Device]:
                fake.log.record("query_devices")
                return [Device(s) for s in fake.serials]

        class config:  # noqa: N801
            def __init__(self) -> None:
                self.serial: str | None = None
                self.streams: dict[stream, tuple[int, int, format, int]] = {}

            def enable_device(self, serial: str) -> None:
                fake.log.record("enable_device", serial)
                self.serial = serial

            def enable_stream(self, s: stream, width: int, height: int, fmt: format, fps: int) -> None:
                fake.log.record("enable_stream", s, width, height, fmt, fps)
                self.streams[s] = (width, height, fmt, fps)

        class pipeline:  # noqa: N801
            def __init__(self) -> None:
                self.cfg: config | None = None

            def start(self, cfg: config) -> Any:
                fake.log.record("start", cfg.serial)
                if fake.fail_start or cfg.serial not in fake.serials:
                    raise RuntimeError("No device connected")
                self.cfg = cfg
                w, h, _, _ = cfg.streams[stream.color]
                c = fake.COLOR
                color = intrinsics(w, h, c.fx, c.fy, c.ppx, c.ppy, list(c.coeffs), c.model)
                video = types.SimpleNamespace(get_intrinsics=lambda: color)
                return types.SimpleNamespace(
                    get_stream=lambda s: types.SimpleNamespace(as_video_stream_profile=lambda: video),
                    get_device=lambda: Device(cfg.serial or ""),
                )

            def wait_for_frames(self, timeout_ms: int = 5000) -> Frameset:
                fake.log.record("wait_for_frames", timeout_ms)
                if self.cfg is None:
                    raise RuntimeError("wait_for_frames cannot be called before start()")
                if fake.timeouts_left > 0:
                    fake.timeouts_left -= 1
                    raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
                w, h, _, _ = self.cfg.streams[stream.color]
                return fake.frameset(w, h)

            def stop(self) -> None:
                fake.log.record("stop")
                self.cfg = None

        class align:  # noqa: N801
            def __init__(self, to: stream) -> None:
                fake.log.record("align", to)
                self.to = to

            def process(self, frames: Frameset) -> Frameset:
                fake.processed.append(list(frames.applied))
                if self.to is not stream.color:
                    return frames
                h, w = frames.color.data.shape[:2]
                d = frames.depth.data
                rows = np.arange(h) * d.shape[0] // h
                cols = np.arange(w) * d.shape[1] // w
                depth = VideoFrame(d[np.ix_(rows, cols)], stream.depth, frames.depth.timestamp)
                return Frameset(depth, frames.color, [*frames.applied, "align"])

        def block(name: str, decimate: bool = False) -> type:
            class Block:
                def __init__(self, *args: Any) -> None:
                    self.options: dict[option, float] = {}
                    self.label = (
                        name if not args else ("depth_to_disparity" if args[0] else "disparity_to_depth")
                    )

                def set_option(self, opt: option, value: float) -> None:
                    self.options[opt] = value

                def process(self, frames: Frameset) -> Frameset:
                    fake.log.record("process", self.label)
                    depth = frames.depth
                    if decimate:
                        k = int(self.options.get(option.filter_magnitude, 2))
                        depth = VideoFrame(depth.data[::k, ::k], stream.depth, depth.timestamp)
                    return Frameset(depth, frames.color, [*frames.applied, self.label])

            return Block

        module = types.ModuleType("pyrealsense2")
        members = {
            "stream": stream,
            "format": format,
            "option": option,
            "camera_info": camera_info,
            "intrinsics": intrinsics,
            "distortion": distortion,
            "context": context,
            "config": config,
            "pipeline": pipeline,
            "align": align,
            "decimation_filter": block("decimation", decimate=True),
            "spatial_filter": block("spatial"),
            "temporal_filter": block("temporal"),
            "disparity_transform": block("disparity"),
            "hole_filling_filter": block("hole_filling"),
        }
        for key, value in members.items():
            setattr(module, key, value)
        return module


def install(monkeypatch: Any, **kwargs: Any) -> FakeRealSense:
    """Put a new fake into ``sys.modules["pyrealsense2"]`` (undone after the test) and return it."""
    fake = FakeRealSense(**kwargs)
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake.module)
    return fake
