"""The control process → worker byte stream: frames and hello round-trip; truncation is caught."""

from __future__ import annotations

import io

import numpy as np
import pytest

from telerehab.errors import MessageError
from telerehab.viz.protocol import PatientDraw, SourceInfo, encode_frame, read_frames


def test_frames_round_trip_and_stop_at_the_end_frame() -> None:
    rows = np.arange(12.0).reshape(3, 4)
    stream = io.BytesIO(
        encode_frame(b"R", 1, rows.tobytes()) + encode_frame(b"T", 0, b'{"a": 1}')
        + encode_frame(b"E", 0) + encode_frame(b"R", 0, b"after the end")
    )
    frames = list(read_frames(stream))
    assert [(k, s) for k, s, _ in frames] == [(b"R", 1), (b"T", 0)]
    np.testing.assert_array_equal(np.frombuffer(frames[0][2]).reshape(3, 4), rows)


def test_a_truncated_frame_is_an_error() -> None:
    whole = encode_frame(b"R", 0, np.zeros(4).tobytes())
    with pytest.raises(MessageError, match="truncated"):
        list(read_frames(io.BytesIO(whole[:-3])))
    with pytest.raises(MessageError, match="truncated frame header"):
        list(read_frames(io.BytesIO(whole[:3])))


def test_source_info_round_trips_and_rejects_garbage() -> None:
    info = SourceInfo(
        role="slave", columns=("tick", "time_s", "wall_time_s", "force_n"), period_s=0.001,
        clock="realtime", scene="rehab_drawer",
        patient=PatientDraw(True, 40.0, 0.15, 0.0), device_workspace_m=None,
    )
    assert SourceInfo.from_json(info.to_json()) == info
    master = SourceInfo(role="master", columns=("tick",), period_s=0.001, clock="lockstep",
                        device_workspace_m=(-0.1, 0.3))
    assert SourceInfo.from_json(master.to_json()) == master
    with pytest.raises(MessageError, match="malformed"):
        SourceInfo.from_json(b'{"role": "slave"}')
    np.testing.assert_allclose(info.patient.force_n(np.array([0.0, 0.15, 0.25])),
                               [6.0, 0.0, -4.0])
