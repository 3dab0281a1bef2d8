"""Server settings: the one place that reads the environment (``ADQN_*`` variables).

Unsafe combinations are refused at construction: a server bound to anything but a loopback address
needs an API key.
"""

from __future__ import annotations

import ipaddress
import socket
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


def is_loopback(host: str) -> bool:
    """Whether ``host`` names only this machine (127.0.0.0/8, ::1 or localhost)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        # A host name other than localhost may resolve anywhere: treat it as public.
        return False


class ServerSettings(BaseSettings):
    """Configuration of the grasp server, from arguments or ``ADQN_<FIELD>`` environment variables.

    Attributes:
        model: path of the ONNX model; its model card (same name, ``.json``) must lie beside it.
        host: bind address. Anything other than loopback needs ``api_key``.
        port: TCP port.
        api_key: shared secret expected in the ``X-API-Key`` header (never a query parameter). Required
            off loopback; when set on loopback it is enforced there too.
        api_key_file: a file holding the API key (one line), read once at start: keeps the key out of the
            process list and the environment. Give this or ``api_key``, not both.
        allowed_hosts: off loopback, the Host header names (without port) the server answers; other
            names get 400 (DNS rebinding). Empty: the bind address, localhost and this machine's names.
        calibration: hand-eye calibration files (from ``adqn calibrate``), each ``FILE`` or ``NAME=FILE``
            (see :mod:`server.cameras`; in ``ADQN_CALIBRATION`` separated by commas): an eye-to-hand file
            lets requests name its fixed camera instead of sending ``T_base_cam``, an eye-in-hand file
            lets them send the flange pose.
        cell: the cell config YAML (``adqn serve --cell``) whose workspace (bounds, yaw) and table height
            the server serves over; it must have the model's trained heightmap size. None: the model
            card's own workspace.
        threads: intra-op threads of the inference backend (None: the runtime's default).
        backend: what runs the model: ``ort`` (onnxruntime fp32), ``openvino`` (the ``fast`` extra),
            ``int8`` (the model's NAME-int8.onnx variant), ``cuda`` (onnxruntime's GPU providers), or
            ``auto``: the fastest of those available whose variant passes its parity gate, timed at start.
        workers: inference threads of one server process; requests beyond them wait in its queue, up to
            ``max_in_flight`` in total.
        processes: server processes on the one port (``adqn serve --workers``), each with its own model,
            threads and queue: ``max_in_flight`` and ``workers`` count per process.
        max_in_flight: requests to the grasp routes of one process being read, served or waiting; more
            get 503.
        request_deadline_s: a request that has not started its inference this long after its headers
            arrived gets 503 instead (it has waited too long in the queue to be worth serving).
        body_timeout_s: the whole request body must arrive within this; else 408.
        idle_timeout_s: the longest pause between two pieces of a request body; else 408.
        retry_after_s: the Retry-After hint sent with a 503.
        max_request_bytes: largest request body accepted; larger ones get 413.
        max_request_pixels: most pixels (views x width x height) one request may carry; checked from the
            meta part's intrinsics, which each image's header must match, before anything is decoded.
        min_coverage: the least fraction of the workspace heightmap a request's views must observe; less
            gets 422 saying how much they covered.
        max_top_k: largest ``top_k`` a request may ask for.
        frame_checks: run ``adqn check-frame``'s checks on every view and put what they find in the
            answer's warnings (and in a low-coverage refusal); they cost about a quarter of a second per
            640 x 480 view on two cores.
        level_table: level each view on the table before fusion (:mod:`adqn.perception.leveling`): its
            pose's tilt and height are corrected by the table plane it sees where that is within 3 deg and
            15 mm and the table fills the view; each view's report says what was done. Off by default.
        warmup_runs: forward passes run at start-up before the server reports ready.
        ui_decisions: answered grasp requests the operator page (``/ui``) keeps and shows, newest first;
            0 turns the recording off (the page then shows only the counters).
    """

    model_config = SettingsConfigDict(env_prefix="ADQN_", extra="ignore", protected_namespaces=())

    model: Path
    host: str = "127.0.0.1"
    port: int = 8000
    api_key: SecretStr | None = None
    api_key_file: Path | None = None
    allowed_hosts: list[str] = Field(default_factory=list)
    calibration: Annotated[list[str], NoDecode] = Field(default_factory=list)
    cell: Path | None = None
    threads: int | None = Field(None, ge=1)
    backend: Literal["auto", "ort", "openvino", "int8", "cuda"] = "ort"
    workers: int = Field(1, ge=1)
    processes: int = Field(1, ge=1)
    max_in_flight: int = Field(4, ge=1)
    request_deadline_s: float = Field(30.0, gt=0)
    body_timeout_s: float = Field(30.0, gt=0)
    idle_timeout_s: float = Field(5.0, gt=0)
    retry_after_s: int = Field(1, ge=0)
    max_request_bytes: int = Field(32 * 1024 * 1024, ge=1024)
    max_request_pixels: int = Field(4 * 1280 * 720, ge=1)
    min_coverage: float = Field(0.05, ge=0.0, le=1.0)
    max_top_k: int = Field(100, ge=1)
    frame_checks: bool = True
    level_table: bool = False
    warmup_runs: int = Field(1, ge=0)
    ui_decisions: int = Field(12, ge=0, le=1000)

    @field_validator("model")
    @classmethod
    def _model_exists(cls, model: Path) -> Path:
        if not model.is_file():
            raise ValueError(
                f"{model} does not exist: give the path of an .onnx file, or export one with "
                "`adqn export RUN --out MODEL.onnx`"
            )
        return model

    @field_validator("calibration", mode="before")
    @classmethod
    def _calibration_list(cls, value: object) -> object:
        # One file (a path, ADQN_CALIBRATION=FILE) as before, several from a list or "A=F1,B=F2".
        if value is None:
            return []
        if isinstance(value, Path):
            return [str(value)]
        if isinstance(value, str):
            return [entry.strip() for entry in value.split(",") if entry.strip()]
        if isinstance(value, (list, tuple)):
            return [str(entry) for entry in value]
        return value

    @field_validator("cell")
    @classmethod
    def _cell_loads(cls, path: Path | None) -> Path | None:
        if path is None:
            return None
        if not path.is_file():
            raise ValueError(f"{path} does not exist: give a cell YAML (see hardware/examples/cell.yaml)")
        from hardware.real_config import load_cell_config

        load_cell_config(path)  # a typo in the file fails here, not after the model has loaded
        return path

    @field_validator("api_key_file")
    @classmethod
    def _key_file_exists(cls, path: Path | None) -> Path | None:
        if path is not None and not path.is_file():
            raise ValueError(
                f"{path} does not exist: write the API key on the first line of a file only the server's "
                "user can read"
            )
        return path

    @field_validator("port")
    @classmethod
    def _port_in_range(cls, port: int) -> int:
        if not 1 <= port <= 65535:
            raise ValueError(f"{port} is not a TCP port: pick one in the range 1-65535 (default 8000)")
        return port

    @model_validator(mode="after")
    def _key_from_file(self) -> ServerSettings:
        if self.api_key_file is None:
            return self
        if self.api_key is not None:
            raise ValueError("give the API key either directly or as a file (api_key_file), not both")
        try:
            key = self.api_key_file.read_text().strip()
        except OSError as err:
            raise ValueError(f"the API key file {self.api_key_file} cannot be read ({err.strerror})") from err
        if not key:
            raise ValueError(
                f"the API key file {self.api_key_file} is empty: write the key on its first line"
            )
        self.api_key = SecretStr(key)
        return self

    @model_validator(mode="after")
    def _safe(self) -> ServerSettings:
        if not is_loopback(self.host) and not self.api_key_value:
            raise ValueError(
                f"refusing to serve on {self.host!r} without an API key: set ADQN_API_KEY or "
                "ADQN_API_KEY_FILE (--api-key-file) to a long random secret, or bind to 127.0.0.1"
            )
        if self.api_key_value is not None and len(self.api_key_value) < 16:
            raise ValueError("ADQN_API_KEY must be at least 16 characters long")
        if self.calibration:
            # Imported here: the reader pulls in the decoders (OpenCV), which `adqn serve`'s cheap checks
            # of a server without calibration files never need.
            from server.cameras import load_calibrations

            load_calibrations(self.calibration)
        if self.workers > self.max_in_flight:
            raise ValueError(f"workers ({self.workers}) must not exceed max_in_flight ({self.max_in_flight})")
        return self

    def host_allow_list(self) -> frozenset[str] | None:
        """The Host names (lower case, no port) this server answers, or None on loopback (no check)."""
        if is_loopback(self.host):
            return None
        if self.allowed_hosts:
            return frozenset(host.lower() for host in self.allowed_hosts)
        names = {"localhost", "127.0.0.1", "::1", socket.gethostname().lower(), socket.getfqdn().lower()}
        if self.host not in ("0.0.0.0", "::"):
            names.add(self.host.lower())
        return frozenset(names)

    @property
    def api_key_value(self) -> str | None:
        """The API key in plain text, or None when none is configured (an empty one counts as none)."""
        if self.api_key is None or not self.api_key.get_secret_value():
            return None
        return self.api_key.get_secret_value()
