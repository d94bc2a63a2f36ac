"""The byte stream from a control process to its visualisation worker: framed, no pickle.

Each frame is a header ``<u32 payload length><u8 kind><u8 source>`` then the payload:

- ``H`` hello: UTF-8 JSON of a :class:`SourceInfo` (sent once per source, first);
- ``R`` rows: float64 (n × n_columns), C order, of the source's signal table;
- ``P`` poses: float64 (n × (3 + nq)), each row ``[tick, time_s, wall_time_s, qpos...]``;
- ``S`` link statistics: float64 ``[tick, time_s, wall_time_s, *LINK_FIELDS]``;
- ``T`` event: UTF-8 JSON ``{"tick", "time_s", "wall_time_s", "level", "text"}``;
- ``E`` end: the worker flushes and exits.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from typing import IO, Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from telerehab.errors import MessageError
from telerehab.viz.entities import Role

F64 = NDArray[np.float64]
FrameKind = Literal[b"H", b"R", b"P", b"S", b"T", b"E"]
_HEADER: Final = struct.Struct("<IcB")


@dataclass(frozen=True, slots=True)
class PatientDraw:
    """What the 3-D view needs of the patient spring (a copy of the slave config's fields).

    Attributes:
        enabled: whether the spring acts.
        stiffness_n_m: its stiffness [N/m].
        rest_position_m: the drawer opening at which it is relaxed [m].
        active_effort_n: the constant extra pull [N].
    """

    enabled: bool
    stiffness_n_m: float
    rest_position_m: float
    active_effort_n: float

    def force_n(self, drawer_m: F64) -> F64:
        """The spring's pull on the drawer front along the opening axis [N], shape of ``drawer_m``.

        f = k (x_rest − x) + f_active when enabled, else 0.
        """
        if not self.enabled:
            return np.zeros_like(drawer_m)
        out: F64 = self.stiffness_n_m * (self.rest_position_m - drawer_m) + self.active_effort_n
        return out


@dataclass(frozen=True, slots=True)
class SourceInfo:
    """One side's description, sent before its data.

    Attributes:
        role: ``"slave"`` or ``"master"``.
        columns: the signal table's columns (``tick``, ``time_s``, ``wall_time_s`` included).
        period_s: the loop period [s].
        clock: ``"realtime"`` or ``"lockstep"`` (loop lateness is drawn in real time only).
        scene: the MuJoCo scene name to draw (slave), or None.
        patient: the patient spring (slave with a drawer), or None.
        device_workspace_m: the master device's (lower, upper) stops [m], or None.
    """

    role: Role
    columns: tuple[str, ...]
    period_s: float
    clock: str
    scene: str | None = None
    patient: PatientDraw | None = None
    device_workspace_m: tuple[float, float] | None = None

    def to_json(self) -> bytes:
        """The hello payload."""
        return json.dumps(asdict(self)).encode()

    @classmethod
    def from_json(cls, payload: bytes) -> SourceInfo:
        """Read a hello payload.

        Raises:
            MessageError: not a valid hello.
        """
        try:
            raw: dict[str, Any] = json.loads(payload)
            patient = raw.pop("patient")
            workspace = raw.pop("device_workspace_m")
            return cls(
                role=raw["role"],
                columns=tuple(raw["columns"]),
                period_s=float(raw["period_s"]),
                clock=str(raw["clock"]),
                scene=raw["scene"],
                patient=PatientDraw(**patient) if patient is not None else None,
                device_workspace_m=tuple(workspace) if workspace is not None else None,
            )
        except (ValueError, KeyError, TypeError) as exc:
            raise MessageError(f"viz hello: malformed ({exc})") from None


def encode_header(kind: FrameKind, source: int, n_bytes: int) -> bytes:
    """The header of a frame whose payload has ``n_bytes`` bytes."""
    return _HEADER.pack(n_bytes, kind, source)


def encode_frame(kind: FrameKind, source: int, payload: bytes = b"") -> bytes:
    """One frame: header and payload."""
    return encode_header(kind, source, len(payload)) + payload


def read_frames(stream: IO[bytes]) -> Iterator[tuple[bytes, int, bytes]]:
    """(kind, source, payload) for each frame until ``E`` or the end of the stream.

    Raises:
        MessageError: the stream ends inside a frame.
    """
    while True:
        header = stream.read(_HEADER.size)
        if not header:
            return
        if len(header) < _HEADER.size:
            raise MessageError("viz stream: truncated frame header")
        length, kind, source = _HEADER.unpack(header)
        payload = stream.read(length) if length else b""
        if len(payload) < length:
            raise MessageError(
                f"viz stream: truncated {kind!r} frame ({len(payload)} of {length} B)"
            )
        if kind == b"E":
            return
        yield kind, source, payload
