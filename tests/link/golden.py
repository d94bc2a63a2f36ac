"""Golden codec cases: messages to encode and payloads to decode, with what the codec gave.

``tests/link/data/codec_golden.json.gz`` holds, for every case built here, the outcome of the
codec as it was before it was generated from one field table (the hand-unrolled one): the
encoded bytes or the rejection (reason, field, message), and for payloads what each decoder
returned. :mod:`tests.link.test_codec_golden` checks today's codec against it, so a rewrite of
the codec cannot change a byte on the wire or a rejection's reason or wording. Regenerate
(only for a deliberate wire change) with ``python -m tests.link.golden``.
"""

import gzip
import json
import math
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

import numpy as np

from telerehab.link.codec import decode, decode_command, decode_feedback, encode
from telerehab.link.messages import (
    ENERGY_MAX_J,
    FORCE_LIMIT_N,
    INT_FIELD_MAX,
    POSITION_LIMIT_M,
    SCHEMA_VERSION,
    VELOCITY_LIMIT_M_S,
    CommandMsg,
    FeedbackMsg,
    MessageRejectedError,
)
from tests.link.malformed import generate_malformed

GOLDEN_PATH: Final = Path(__file__).parent / "data" / "codec_golden.json.gz"

_SIDS: Final = ("s", "test-session_1", "A" * 31, "B" * 32, "x_" * 32)


def _command(sid: str, i: int, **changes: Any) -> CommandMsg:
    msg = CommandMsg(
        SCHEMA_VERSION,
        sid,
        i,
        7 * i,
        i * 1e-3,
        1_700_000_000_000_000_000 + i,
        0.125 - i * 1e-4,
        -0.5 + i * 1e-3,
        1.5 * i,
        0.25,
        i % 8,
        12345 + i,
    )
    return msg._replace(**changes)


def _feedback(sid: str, i: int, **changes: Any) -> FeedbackMsg:
    msg = FeedbackMsg(
        SCHEMA_VERSION,
        sid,
        i,
        7 * i,
        i * 1e-3,
        1_700_000_000_000_000_000 + i,
        -3.5 * i,
        0.125 - i * 1e-4,
        -0.5 + i * 1e-3,
        0.01 * i,
        1.5 * i,
        0.25,
        i % 16,
        999 + i,
    )
    return msg._replace(**changes)


_EDGE_VALUES: Final[dict[str, tuple[object, ...]]] = {
    "seq": (0, INT_FIELD_MAX, INT_FIELD_MAX + 1, -1, np.int64(5), np.uint8(3), True, 1.0, "1"),
    "sender_tick": (0, INT_FIELD_MAX, -1, np.int32(9), False, None),
    "sender_time_s": (
        0,
        0.0,
        -0.0,
        1e308,
        math.inf,
        math.nan,
        -1e-300,
        np.float32(0.5),
        3,
        np.float64(2.0),
        True,
        "0",
        10**400,
    ),
    "sender_wall_time_ns": (0, INT_FIELD_MAX, INT_FIELD_MAX + 1, np.int64(7), 1.5),
    "position_m": (
        POSITION_LIMIT_M,
        -POSITION_LIMIT_M,
        2.0000000001,
        -math.inf,
        1,
        np.float16(1.5),
        math.nan,
        False,
        [0.1],
    ),
    "velocity_m_s": (VELOCITY_LIMIT_M_S, -VELOCITY_LIMIT_M_S, 5.1, -2, np.float64(-1.25)),
    "energy_in_j": (0.0, ENERGY_MAX_J, -1e-9, math.inf, 4),
    "energy_out_j": (0.0, -0.0, -0.1, math.nan),
    "flags": (0, 1, 7, 15, 8, 16, -1, 255, np.int64(2), True, 2.0),
    "epoch": (0, INT_FIELD_MAX, INT_FIELD_MAX + 1, -5, np.uint64(3)),
    "schema_version": (1, 2, 0, True, np.int64(1), 1.0),
    "session_id": ("", "a" * 64, "a" * 65, "bad id", "é", 5, b"abc", None),
    "force_n": (FORCE_LIMIT_N, -FORCE_LIMIT_N, 1000.5, -math.inf, np.float32(-12.5), 7),
    "drawer_position_m": (POSITION_LIMIT_M, -2.5, math.nan, 0),
}


def encode_cases() -> list[Any]:
    """The objects to encode: valid messages of every session-id length class, every field's
    edge values (numpy scalars, ints for floats, bools, out of range, wrong types), and
    non-messages."""
    cases: list[Any] = []
    for sid in _SIDS:
        for i in range(4):
            cases += [_command(sid, i), _feedback(sid, i)]
    for field, values in _EDGE_VALUES.items():
        for value in values:
            if field in CommandMsg._fields:
                cases.append(_command("edge", 3, **{field: value}))
            if field in FeedbackMsg._fields:
                cases.append(_feedback("edge", 3, **{field: value}))
    cases += [None, (1, "s"), {"type": "cmd"}, 3]
    return cases


def decode_payloads() -> list[bytes]:
    """The payloads to decode: valid encodings, the malformed catalogue for both keys, and
    valid encodings with one to three bytes changed (which the template path must pass to
    msgpack or refuse)."""
    valid = [encode(m) for m in encode_cases()[: 8 * len(_SIDS)]]
    payloads = list(valid)
    for template in (_command("edge", 3), _feedback("edge", 3)):
        malformed = generate_malformed(
            200, np.random.default_rng(20261218), session_id="edge", template=template
        )
        payloads += [m.payload for m in malformed]
    rnd = random.Random(20261218)
    for _ in range(600):
        data = bytearray(rnd.choice(valid))
        for _ in range(rnd.choice((1, 1, 1, 2, 3))):
            data[rnd.randrange(len(data))] = rnd.randrange(256)
        payloads.append(bytes(data))
    return payloads


def _outcome(fn: Callable[[Any], object], arg: Any) -> dict[str, Any]:
    try:
        result = fn(arg)
    except MessageRejectedError as exc:
        return {"reason": exc.reason.value, "field": exc.field, "text": str(exc)}
    if isinstance(result, bytes):
        return {"bytes": result.hex()}
    return {"type": type(result).__name__, "repr": repr(tuple(result))}  # type: ignore[arg-type]


def outcomes() -> dict[str, Any]:
    """What the codec does with every case (the golden file's content)."""
    decoders = {"command": decode_command, "feedback": decode_feedback, "any": decode}
    return {
        "encode": [_outcome(encode, case) for case in encode_cases()],
        "decode": [
            {"payload": p.hex(), **{k: _outcome(f, p) for k, f in decoders.items()}}
            for p in decode_payloads()
        ],
    }


def load_golden() -> dict[str, Any]:
    """The golden outcomes as recorded."""
    golden: dict[str, Any] = json.loads(gzip.decompress(GOLDEN_PATH.read_bytes()))
    return golden


if __name__ == "__main__":
    text = json.dumps(outcomes(), separators=(",", ":")) + "\n"
    GOLDEN_PATH.write_bytes(gzip.compress(text.encode(), mtime=0))
