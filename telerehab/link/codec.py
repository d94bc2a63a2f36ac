"""The one wire codec of the link: messages as msgpack maps with short, unit-suffixed keys.

Wire format (schema version 1): one msgpack map per message, UTF-8 string keys, exactly these:

    key       type   meaning                                          allowed
    type      str    "cmd" (master→slave) or "fb" (slave→master)      one of the two
    v         int    schema version                                   1
    sid       str    session id                                       1-64 of [A-Za-z0-9_-]
    seq       int    sequence number of this stream, +1 per message   0 .. 2**63-1
    tick      int    sender's control-loop tick                       0 .. 2**63-1
    t_s       float  sender's sim time [s]                            finite, >= 0
    wall_ns   int    sender's wall clock, Unix epoch [ns]             0 .. 2**63-1
    ep        int    sender's stream epoch: random per sender start   0 .. 2**63-1
    f_n       float  (fb only) interaction force, task axis [N]       |f| <= 1000
    x_m       float  position along the task axis [m]                 |x| <= 2
    v_m_s     float  velocity along the task axis [m/s]               |v| <= 5
    drawer_m  float  (fb only) drawer opening [m]                     |x| <= 2
    e_in_j    float  port energy in (passivity), 0 when off [J]       finite, >= 0
    e_out_j   float  port energy out (passivity), 0 when off [J]      finite, >= 0
    flags     int    bits: cmd ENABLE=1 PASSIVITY=2 HOLD=4;           no other bit
                     fb SAFE_HOLD=1 LIMIT_ACTIVE=2 PASSIVITY=4 RECORDING=8

Floats are sent as float64; a decoder accepts integers where a float is expected but never
booleans. No other key is allowed. Decoding checks, in this order: length, msgpack syntax, one
map whose keys are strings each present once, no extension types (UNDECODABLE), ``v``
(WRONG_VERSION), ``type`` (WRONG_TYPE), the key set (BAD_FIELD), then each field in table
order (BAD_FIELD, NOT_FINITE, OUT_OF_RANGE); the first failure is reported.

:func:`encode` writes the keys in table order with a fixed layout: ``seq``, ``tick``,
``wall_ns`` and ``ep`` as msgpack uint64 (``0xcf``), ``v`` and ``flags`` as positive fixints
(one byte), every float as a float64 (``0xcb``), so a message's length depends only on its
type and session id. That is one of the encodings the format allows, not a narrower format:
the decoders accept any msgpack encoding of the map. A payload laid out exactly so is decoded
with one ``struct`` unpack and checked by packing the values back and comparing the bytes
(equal only if every key, type byte and header is the template's); anything else goes through
msgpack and the checks above. Both paths accept and reject the same payloads, for the same
reasons.
"""

import functools
import math
import numbers
import struct
from collections.abc import Callable
from typing import Any, Final, Literal, NoReturn

import msgpack

from telerehab.link.keys import SESSION_ID_ALLOWED, is_valid_session_id
from telerehab.link.messages import (
    COMMAND_FLAGS_MASK,
    ENERGY_MAX_J,
    FEEDBACK_FLAGS_MASK,
    FORCE_LIMIT_N,
    INT_FIELD_MAX,
    MAX_MESSAGE_BYTES,
    POSITION_LIMIT_M,
    SCHEMA_VERSION,
    TIME_MAX_S,
    VELOCITY_LIMIT_M_S,
    CommandMsg,
    FeedbackMsg,
    LinkMsg,
    MessageRejectedError,
    RejectReason,
)

MsgType = Literal["cmd", "fb"]
"""Value of the ``type`` key."""

Payload = bytes | bytearray | memoryview
"""What the decoders accept."""

COMMAND_TYPE: Final = "cmd"
FEEDBACK_TYPE: Final = "fb"

_FLOAT: Final = 0
_INT: Final = 1

# (wire key, kind, low, high, allowed-in-words) for the numeric fields, in constructor order.
_FieldSpec = tuple[str, int, float, float, str]
_HEADER_SPECS: Final[tuple[_FieldSpec, ...]] = (
    ("seq", _INT, 0, INT_FIELD_MAX, "int in [0, 2**63-1]"),
    ("tick", _INT, 0, INT_FIELD_MAX, "int in [0, 2**63-1]"),
    ("t_s", _FLOAT, 0.0, TIME_MAX_S, "finite number >= 0"),
    ("wall_ns", _INT, 0, INT_FIELD_MAX, "int in [0, 2**63-1]"),
    ("ep", _INT, 0, INT_FIELD_MAX, "int in [0, 2**63-1]"),
)
_ENERGY_SPECS: Final[tuple[_FieldSpec, ...]] = (
    ("e_in_j", _FLOAT, 0.0, ENERGY_MAX_J, "finite number >= 0"),
    ("e_out_j", _FLOAT, 0.0, ENERGY_MAX_J, "finite number >= 0"),
)
_POS: Final[_FieldSpec] = (
    "x_m",
    _FLOAT,
    -POSITION_LIMIT_M,
    POSITION_LIMIT_M,
    f"number in [-{POSITION_LIMIT_M}, {POSITION_LIMIT_M}]",
)
_VEL: Final[_FieldSpec] = (
    "v_m_s",
    _FLOAT,
    -VELOCITY_LIMIT_M_S,
    VELOCITY_LIMIT_M_S,
    f"number in [-{VELOCITY_LIMIT_M_S}, {VELOCITY_LIMIT_M_S}]",
)
_FORCE: Final[_FieldSpec] = (
    "f_n",
    _FLOAT,
    -FORCE_LIMIT_N,
    FORCE_LIMIT_N,
    f"number in [-{FORCE_LIMIT_N}, {FORCE_LIMIT_N}]",
)
_DRAWER: Final[_FieldSpec] = (
    "drawer_m",
    _FLOAT,
    -POSITION_LIMIT_M,
    POSITION_LIMIT_M,
    f"number in [-{POSITION_LIMIT_M}, {POSITION_LIMIT_M}]",
)
_COMMAND_SPECS: Final = (*_HEADER_SPECS, _POS, _VEL, *_ENERGY_SPECS)
_FEEDBACK_SPECS: Final = (*_HEADER_SPECS, _FORCE, _POS, _VEL, _DRAWER, *_ENERGY_SPECS)

_COMMAND_KEYS: Final = frozenset(
    ("type", "v", "sid", "flags", *(spec[0] for spec in _COMMAND_SPECS))
)
_FEEDBACK_KEYS: Final = frozenset(
    ("type", "v", "sid", "flags", *(spec[0] for spec in _FEEDBACK_SPECS))
)

_COMMAND_KEYS_N: Final = len(_COMMAND_KEYS)
_FEEDBACK_KEYS_N: Final = len(_FEEDBACK_KEYS)
_SESSION_ID_MEMO_SIZE: Final = 8
"""Session-id strings whose verdict is remembered (a link carries one or two)."""

# Precomputed bounds and masks: a negated or inverted global costs an allocation per use.
_NEG_POSITION_LIMIT_M: Final = -POSITION_LIMIT_M
_NEG_VELOCITY_LIMIT_M_S: Final = -VELOCITY_LIMIT_M_S
_NEG_FORCE_LIMIT_N: Final = -FORCE_LIMIT_N
_COMMAND_BAD_FLAGS: Final = ~COMMAND_FLAGS_MASK
_FEEDBACK_BAD_FLAGS: Final = ~FEEDBACK_FLAGS_MASK

# -- the fixed layout (see the module docstring) ----------------------------------------------
# A layout is the msgpack bytes of the map with the values cut out: a head (map header, type,
# version, "sid" and the session id's str header), the session id, then per field its key and
# type byte followed by the value, as struct codes: Q uint64, d float64, B a positive fixint
# (its own type byte; valid flags are < 0x80).
_TYPE_BYTES: Final = {"Q": b"\xcf", "d": b"\xcb", "B": b""}  # B: a positive fixint
_COMMAND_LAYOUT_FIELDS: Final = (
    ("seq", "Q"),
    ("tick", "Q"),
    ("t_s", "d"),
    ("wall_ns", "Q"),
    ("ep", "Q"),
    ("x_m", "d"),
    ("v_m_s", "d"),
    ("e_in_j", "d"),
    ("e_out_j", "d"),
    ("flags", "B"),
)
_FEEDBACK_LAYOUT_FIELDS: Final = (
    ("seq", "Q"),
    ("tick", "Q"),
    ("t_s", "d"),
    ("wall_ns", "Q"),
    ("ep", "Q"),
    ("f_n", "d"),
    ("x_m", "d"),
    ("v_m_s", "d"),
    ("drawer_m", "d"),
    ("e_in_j", "d"),
    ("e_out_j", "d"),
    ("flags", "B"),
)
_MAX_SESSION_BYTES: Final = 64
"""Longest session id (``keys.SESSION_ID_MAX_LEN``; ASCII, so as many bytes)."""
_MEMO_LIMIT: Final = 64
"""Entries a layout memo holds before it is cleared (a link uses one or two session ids)."""


def _key_bytes(key: str, code: str) -> bytes:
    """A field's constant part in the layout: the packed key, then the value's type byte."""
    packed: bytes = msgpack.packb(key)
    return packed + _TYPE_BYTES[code]


def _layout_head(msg_type: MsgType, n_keys: int, sid_len: int) -> bytes:
    """Map header, ``type``, ``v``, the ``sid`` key and the str header of an ``sid_len`` id."""
    packed: bytes = msgpack.packb({"type": msg_type, "v": SCHEMA_VERSION})
    sid_header = bytes((0xA0 | sid_len,)) if sid_len < 32 else bytes((0xD9, sid_len))
    entries = (0x80 | n_keys).to_bytes(1, "big")
    sid_key: bytes = msgpack.packb("sid")
    return entries + packed[1:] + sid_key + sid_header


def _layout_formats(
    fields: tuple[tuple[str, str], ...], head_len: int, sid_len: int
) -> tuple[str, str]:
    """The struct formats of a layout (pack: constants as ``s`` fields; unpack: them skipped).

    With ``sid_len`` 0 the session id is part of the head (a per-session encoder).
    """
    sid = f"{sid_len}s" if sid_len else ""
    pack_fmt = f">{head_len}s{sid}"
    unpack_fmt = f">{head_len}x{sid}"
    for key, code in fields:
        n = len(_key_bytes(key, code))
        pack_fmt += f"{n}s{code}"
        unpack_fmt += f"{n}x{code}"
    return pack_fmt, unpack_fmt


_Layout = tuple[bytes, Callable[..., bytes], Callable[[bytes], tuple[Any, ...]]]
"""(head, pack, unpack) of one message type and session-id length."""


def _build_layouts(msg_type: MsgType, fields: tuple[tuple[str, str], ...]) -> dict[int, _Layout]:
    """The layouts of one message type for every session-id length, by encoded size."""
    layouts: dict[int, _Layout] = {}
    for sid_len in range(1, _MAX_SESSION_BYTES + 1):
        head = _layout_head(msg_type, 3 + len(fields), sid_len)
        pack_fmt, unpack_fmt = _layout_formats(fields, len(head), sid_len)
        packer, unpacker = struct.Struct(pack_fmt), struct.Struct(unpack_fmt)
        assert packer.size == unpacker.size
        layouts[packer.size] = (head, packer.pack, unpacker.unpack)
    return layouts


_COMMAND_LAYOUTS: Final = _build_layouts(COMMAND_TYPE, _COMMAND_LAYOUT_FIELDS)
_FEEDBACK_LAYOUTS: Final = _build_layouts(FEEDBACK_TYPE, _FEEDBACK_LAYOUT_FIELDS)
(
    _K_SEQ,
    _K_TICK,
    _K_T,
    _K_WALL,
    _K_EP,
    _K_X,
    _K_V,
    _K_EIN,
    _K_EOUT,
    _K_FLAGS,
) = (_key_bytes(key, code) for key, code in _COMMAND_LAYOUT_FIELDS)
_K_F = _key_bytes("f_n", "d")
_K_DRAWER = _key_bytes("drawer_m", "d")
_new_tuple: Final = tuple.__new__
"""Builds a message from a tuple in field order (spares the named tuple's Python ``__new__``)."""

_Encoder = tuple[bytes, Callable[..., bytes]]
"""(head with the session id, pack) of one message type and one session id."""
_COMMAND_ENCODERS: dict[str, _Encoder] = {}
_FEEDBACK_ENCODERS: dict[str, _Encoder] = {}
_SESSIONS: dict[bytes, str] = {}
"""Session ids seen by the decoders' template path and found valid, by their bytes."""


def _encoder(
    session_id: str,
    encoders: dict[str, _Encoder],
    msg_type: MsgType,
    fields: tuple[tuple[str, str], ...],
) -> _Encoder:
    """The layout of one (valid) session id: (head with the id, pack), built on first use."""
    encoder = encoders.get(session_id)
    if encoder is None:
        sid = session_id.encode()
        head = _layout_head(msg_type, 3 + len(fields), len(sid)) + sid
        pack_fmt, _ = _layout_formats(fields, len(head), 0)
        encoder = (head, struct.Struct(pack_fmt).pack)
        if len(encoders) >= _MEMO_LIMIT:
            encoders.clear()
        encoders[session_id] = encoder
    return encoder


def _session_of(sid: bytes) -> str | None:
    """The session id in a template payload's ``sid`` bytes if it is valid, else None."""
    session_id = _SESSIONS.get(sid)
    if session_id is None:
        try:
            text = sid.decode()
        except UnicodeDecodeError:
            return None
        if not is_valid_session_id(text):
            return None
        if len(_SESSIONS) >= _MEMO_LIMIT:
            _SESSIONS.clear()
        session_id = _SESSIONS[sid] = text
    return session_id


def encode(msg: LinkMsg) -> bytes:
    """Encode a message for the wire, validating it first.

    What is sent is exactly what the decoders accept: the wire map is checked by the same code
    that checks received messages. Numeric fields may be any real number type (numpy scalars
    included) but not booleans; floats are sent as float64.

    Args:
        msg: the message to send.

    Returns:
        The msgpack bytes (165 bytes for a command, 195 for a feedback, with a 9-character
        session id; one more byte per further character).

    Raises:
        MessageRejectedError: BAD_FIELD, NOT_FINITE or OUT_OF_RANGE if a field is of the
            wrong type, not finite or out of range (``field`` says which), WRONG_VERSION if
            ``schema_version`` is not SCHEMA_VERSION, WRONG_TYPE if ``msg`` is not a message.
    """
    # Fast path: a message whose fields are already plain ints and floats, all in range, is
    # packed as it stands; the predicate is the decoders' own (_command_ok, _feedback_ok).
    if type(msg) is CommandMsg:
        (version, session_id, seq, tick, t_s, wall_ns, x_m, v_m_s, e_in_j, e_out_j, flags, ep) = msg
        if (
            type(version) is int
            and version == SCHEMA_VERSION
            and _command_ok(
                session_id, seq, tick, t_s, wall_ns, ep, x_m, v_m_s, e_in_j, e_out_j, flags
            )
        ):
            head, pack = _COMMAND_ENCODERS.get(session_id) or _encoder(
                session_id, _COMMAND_ENCODERS, COMMAND_TYPE, _COMMAND_LAYOUT_FIELDS
            )
            return pack(
                head, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep,
                _K_X, x_m, _K_V, v_m_s, _K_EIN, e_in_j, _K_EOUT, e_out_j, _K_FLAGS, flags,
            )
    elif type(msg) is FeedbackMsg:
        (
            version,
            session_id,
            seq,
            tick,
            t_s,
            wall_ns,
            f_n,
            x_m,
            v_m_s,
            drawer_m,
            e_in_j,
            e_out_j,
            flags,
            ep,
        ) = msg
        if (
            type(version) is int
            and version == SCHEMA_VERSION
            and _feedback_ok(
                session_id,
                seq,
                tick,
                t_s,
                wall_ns,
                ep,
                f_n,
                x_m,
                v_m_s,
                drawer_m,
                e_in_j,
                e_out_j,
                flags,
            )
        ):
            head, pack = _FEEDBACK_ENCODERS.get(session_id) or _encoder(
                session_id, _FEEDBACK_ENCODERS, FEEDBACK_TYPE, _FEEDBACK_LAYOUT_FIELDS
            )
            return pack(
                head, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep,
                _K_F, f_n, _K_X, x_m, _K_V, v_m_s, _K_DRAWER, drawer_m, _K_EIN, e_in_j,
                _K_EOUT, e_out_j, _K_FLAGS, flags,
            )
    return _encode_converted(msg)


def _encode_converted(msg: LinkMsg) -> bytes:
    """Encode any message :func:`encode` accepts: convert every field, check the map, pack."""
    wire: dict[str, object]
    if isinstance(msg, CommandMsg):
        wire = {
            "type": COMMAND_TYPE,
            "v": _to_int("v", msg.schema_version),
            "sid": msg.session_id,
            "seq": _to_int("seq", msg.seq),
            "tick": _to_int("tick", msg.sender_tick),
            "t_s": _to_float("t_s", msg.sender_time_s),
            "wall_ns": _to_int("wall_ns", msg.sender_wall_time_ns),
            "ep": _to_int("ep", msg.epoch),
            "x_m": _to_float("x_m", msg.position_m),
            "v_m_s": _to_float("v_m_s", msg.velocity_m_s),
            "e_in_j": _to_float("e_in_j", msg.energy_in_j),
            "e_out_j": _to_float("e_out_j", msg.energy_out_j),
            "flags": _to_int("flags", msg.flags),
        }
        check: Callable[[dict[Any, Any]], LinkMsg] = _check_command
    elif isinstance(msg, FeedbackMsg):
        wire = {
            "type": FEEDBACK_TYPE,
            "v": _to_int("v", msg.schema_version),
            "sid": msg.session_id,
            "seq": _to_int("seq", msg.seq),
            "tick": _to_int("tick", msg.sender_tick),
            "t_s": _to_float("t_s", msg.sender_time_s),
            "wall_ns": _to_int("wall_ns", msg.sender_wall_time_ns),
            "ep": _to_int("ep", msg.epoch),
            "f_n": _to_float("f_n", msg.force_n),
            "x_m": _to_float("x_m", msg.position_m),
            "v_m_s": _to_float("v_m_s", msg.velocity_m_s),
            "drawer_m": _to_float("drawer_m", msg.drawer_position_m),
            "e_in_j": _to_float("e_in_j", msg.energy_in_j),
            "e_out_j": _to_float("e_out_j", msg.energy_out_j),
            "flags": _to_int("flags", msg.flags),
        }
        check = _check_feedback
    else:
        raise MessageRejectedError(
            RejectReason.WRONG_TYPE,
            f"cannot encode a {type(msg).__name__}",
            allowed="CommandMsg or FeedbackMsg",
        )
    if wire["v"] != SCHEMA_VERSION:
        raise MessageRejectedError(
            RejectReason.WRONG_VERSION,
            f"cannot encode schema version {wire['v']}",
            field="v",
            value=wire["v"],
            allowed=str(SCHEMA_VERSION),
        )
    checked = check(wire)
    if type(checked) is CommandMsg:
        return _pack_command(checked)
    assert type(checked) is FeedbackMsg
    return _pack_feedback(checked)


def _pack_command(msg: CommandMsg) -> bytes:
    """The wire bytes of a command known to be valid, in the fixed layout."""
    (_, session_id, seq, tick, t_s, wall_ns, x_m, v_m_s, e_in_j, e_out_j, flags, ep) = msg
    head, pack = _COMMAND_ENCODERS.get(session_id) or _encoder(
        session_id, _COMMAND_ENCODERS, COMMAND_TYPE, _COMMAND_LAYOUT_FIELDS
    )
    return pack(
        head, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep,
        _K_X, x_m, _K_V, v_m_s, _K_EIN, e_in_j, _K_EOUT, e_out_j, _K_FLAGS, flags,
    )


def _pack_feedback(msg: FeedbackMsg) -> bytes:
    """The wire bytes of a feedback known to be valid, in the fixed layout."""
    (_, session_id, seq, tick, t_s, wall_ns, f_n, x_m, v_m_s, drawer_m, e_in_j, e_out_j, flags,
     ep) = msg
    head, pack = _FEEDBACK_ENCODERS.get(session_id) or _encoder(
        session_id, _FEEDBACK_ENCODERS, FEEDBACK_TYPE, _FEEDBACK_LAYOUT_FIELDS
    )
    return pack(
        head, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep, _K_F, f_n,
        _K_X, x_m, _K_V, v_m_s, _K_DRAWER, drawer_m, _K_EIN, e_in_j, _K_EOUT, e_out_j,
        _K_FLAGS, flags,
    )


def decode_command(data: Payload) -> CommandMsg:
    """Decode and validate a master→slave command.

    Args:
        data: the received bytes (``bytes``, ``bytearray`` or ``memoryview``).

    Returns:
        The command, known to obey every limit in ``messages.py``.

    Raises:
        MessageRejectedError: (a ``MessageError``) with ``reason`` UNDECODABLE, WRONG_VERSION,
            WRONG_TYPE, BAD_FIELD, NOT_FINITE or OUT_OF_RANGE; never anything else, whatever
            ``data`` holds.
    """
    if type(data) is bytes:
        layout = _COMMAND_LAYOUTS.get(len(data))
        if layout is not None:
            # The template path (module docstring): the unpacked values packed back give the
            # same bytes only if every constant byte is the layout's, so this is the map
            # msgpack would decode; struct's codes make the types right, leaving the ranges.
            head, pack, unpack = layout
            (sid, seq, tick, t_s, wall_ns, ep, x_m, v_m_s, e_in_j, e_out_j, flags) = unpack(data)
            if (
                pack(
                    head, sid, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep,
                    _K_X, x_m, _K_V, v_m_s, _K_EIN, e_in_j, _K_EOUT, e_out_j, _K_FLAGS, flags,
                )
                == data
                and (seq | tick | wall_ns | ep) <= INT_FIELD_MAX  # uint64: all >= 0
                and 0.0 <= t_s <= TIME_MAX_S  # False for NaN, as every range below
                and _NEG_POSITION_LIMIT_M <= x_m <= POSITION_LIMIT_M
                and _NEG_VELOCITY_LIMIT_M_S <= v_m_s <= VELOCITY_LIMIT_M_S
                and 0.0 <= e_in_j <= ENERGY_MAX_J
                and 0.0 <= e_out_j <= ENERGY_MAX_J
                and not flags & _COMMAND_BAD_FLAGS
                and (session_id := _SESSIONS.get(sid) or _session_of(sid)) is not None
            ):
                return _new_tuple(
                    CommandMsg,
                    (SCHEMA_VERSION, session_id, seq, tick, t_s, wall_ns, x_m, v_m_s, e_in_j,
                     e_out_j, flags, ep),
                )
    obj = _unpack(data)
    msg = _fast_command(obj)
    if msg is None:
        _check_header(obj, COMMAND_TYPE)
        msg = _check_command(obj)
    return msg


def decode_feedback(data: Payload) -> FeedbackMsg:
    """Decode and validate a slave→master feedback message.

    Args:
        data: the received bytes (``bytes``, ``bytearray`` or ``memoryview``).

    Returns:
        The feedback, known to obey every limit in ``messages.py``.

    Raises:
        MessageRejectedError: as :func:`decode_command`.
    """
    if type(data) is bytes:
        layout = _FEEDBACK_LAYOUTS.get(len(data))
        if layout is not None:  # the template path: see decode_command
            head, pack, unpack = layout
            (sid, seq, tick, t_s, wall_ns, ep, f_n, x_m, v_m_s, drawer_m, e_in_j, e_out_j,
             flags) = unpack(data)
            if (
                pack(
                    head, sid, _K_SEQ, seq, _K_TICK, tick, _K_T, t_s, _K_WALL, wall_ns, _K_EP, ep,
                    _K_F, f_n, _K_X, x_m, _K_V, v_m_s, _K_DRAWER, drawer_m, _K_EIN, e_in_j,
                    _K_EOUT, e_out_j, _K_FLAGS, flags,
                )
                == data
                and (seq | tick | wall_ns | ep) <= INT_FIELD_MAX
                and 0.0 <= t_s <= TIME_MAX_S
                and _NEG_FORCE_LIMIT_N <= f_n <= FORCE_LIMIT_N
                and _NEG_POSITION_LIMIT_M <= x_m <= POSITION_LIMIT_M
                and _NEG_VELOCITY_LIMIT_M_S <= v_m_s <= VELOCITY_LIMIT_M_S
                and _NEG_POSITION_LIMIT_M <= drawer_m <= POSITION_LIMIT_M
                and 0.0 <= e_in_j <= ENERGY_MAX_J
                and 0.0 <= e_out_j <= ENERGY_MAX_J
                and not flags & _FEEDBACK_BAD_FLAGS
                and (session_id := _SESSIONS.get(sid) or _session_of(sid)) is not None
            ):
                return _new_tuple(
                    FeedbackMsg,
                    (SCHEMA_VERSION, session_id, seq, tick, t_s, wall_ns, f_n, x_m, v_m_s,
                     drawer_m, e_in_j, e_out_j, flags, ep),
                )
    obj = _unpack(data)
    msg = _fast_feedback(obj)
    if msg is None:
        _check_header(obj, FEEDBACK_TYPE)
        msg = _check_feedback(obj)
    return msg


def decode(data: Payload) -> LinkMsg:
    """Decode either message type, dispatching on the ``type`` key.

    Args:
        data: the received bytes.

    Returns:
        A :class:`CommandMsg` or a :class:`FeedbackMsg`.

    Raises:
        MessageRejectedError: as :func:`decode_command`; WRONG_TYPE if ``type`` is neither.
    """
    obj = _unpack(data)
    _check_header(obj, None)
    if obj["type"] == COMMAND_TYPE:
        return _check_command(obj)
    return _check_feedback(obj)


def _unpack(data: object) -> dict[Any, Any]:
    """Unpack bytes into one map with as many distinct keys as entries (else UNDECODABLE)."""
    if type(data) is not bytes and not isinstance(data, (bytes, bytearray, memoryview)):
        raise MessageRejectedError(
            RejectReason.UNDECODABLE,
            f"payload is a {type(data).__name__}",
            allowed="bytes",
        )
    size = data.nbytes if type(data) is memoryview else len(data)
    if size > MAX_MESSAGE_BYTES:
        raise MessageRejectedError(
            RejectReason.UNDECODABLE,
            f"payload is {size} bytes long",
            allowed=f"at most {MAX_MESSAGE_BYTES} bytes",
        )
    try:
        # max_ext_len=0 refuses every extension type; the other limits follow from the length.
        obj = msgpack.unpackb(
            data,
            raw=False,
            use_list=False,
            strict_map_key=True,
            max_ext_len=0,
            ext_hook=_refuse_extension,
        )
    except (ValueError, TypeError, OverflowError, BufferError, msgpack.UnpackException) as exc:
        # ValueError covers msgpack's FormatError, StackError, ExtraData and UnicodeDecodeError;
        # BufferError a memoryview of multi-byte items.
        raise MessageRejectedError(
            RejectReason.UNDECODABLE, f"not valid msgpack: {exc}", allowed="one msgpack map"
        ) from exc
    if type(obj) is not dict:
        raise MessageRejectedError(
            RejectReason.UNDECODABLE,
            f"top-level msgpack object is a {type(obj).__name__}",
            allowed="one msgpack map",
        )
    # A repeated key collapses into one dict entry (the last value wins, where another decoder
    # might keep the first): compare the map header's entry count with what was decoded.
    entries = _map_header_entries(data)
    if entries != len(obj):
        raise MessageRejectedError(
            RejectReason.UNDECODABLE,
            f"the map holds {entries} entries but only {len(obj)} distinct keys",
            allowed="one msgpack map with string keys, each once",
        )
    return obj


def _check_header(obj: dict[Any, Any], expected_type: MsgType | None) -> None:
    """Check that every key is a string, then ``v``, then ``type``; see the module docstring."""
    for key in obj:
        if type(key) is not str:
            raise MessageRejectedError(
                RejectReason.UNDECODABLE,
                f"a map key is a {type(key).__name__}",
                value=key,
                allowed="one msgpack map with string keys, each once",
            )
    version = obj.get("v")
    if type(version) is not int:
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            "schema version missing or not an int",
            field="v",
            value=version,
            allowed=f"int {SCHEMA_VERSION}",
        )
    if version != SCHEMA_VERSION:
        raise MessageRejectedError(
            RejectReason.WRONG_VERSION,
            f"schema version {version}",
            field="v",
            value=version,
            allowed=str(SCHEMA_VERSION),
        )
    msg_type = obj.get("type")
    if type(msg_type) is not str:
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            "message type missing or not a string",
            field="type",
            value=msg_type,
            allowed='"cmd" or "fb"',
        )
    if expected_type is None:
        if msg_type != COMMAND_TYPE and msg_type != FEEDBACK_TYPE:
            raise MessageRejectedError(
                RejectReason.WRONG_TYPE,
                f"unknown message type {msg_type!r}",
                field="type",
                value=msg_type,
                allowed='"cmd" or "fb"',
            )
    elif msg_type != expected_type:
        raise MessageRejectedError(
            RejectReason.WRONG_TYPE,
            f"expected a {expected_type!r} message",
            field="type",
            value=msg_type,
            allowed=repr(expected_type),
        )


def _command_ok(
    session_id: object,
    seq: object,
    tick: object,
    t_s: object,
    wall_ns: object,
    ep: object,
    x_m: object,
    v_m_s: object,
    e_in_j: object,
    e_out_j: object,
    flags: object,
) -> bool:
    """Whether a command's fields are right as they stand: ints as int, floats as float, in range.

    One boolean expression, the fast path of both encoding and decoding; False sends the caller
    to the field-by-field checks that find the first bad field (or convert ints sent for floats).
    """
    # The four counters in one range check: for ints, 0 <= a | b | c | d <= 2**63-1 exactly
    # when each is (an OR is negative if any operand is, and >= 2**63 if any is). A negative
    # flags value has bits outside every mask.
    return (
        type(seq) is int
        and type(tick) is int
        and type(wall_ns) is int
        and type(ep) is int
        and 0 <= (seq | tick | wall_ns | ep) <= INT_FIELD_MAX
        and type(t_s) is float
        and 0.0 <= t_s <= TIME_MAX_S
        and type(x_m) is float
        and _NEG_POSITION_LIMIT_M <= x_m <= POSITION_LIMIT_M
        and type(v_m_s) is float
        and _NEG_VELOCITY_LIMIT_M_S <= v_m_s <= VELOCITY_LIMIT_M_S
        and type(e_in_j) is float
        and 0.0 <= e_in_j <= ENERGY_MAX_J
        and type(e_out_j) is float
        and 0.0 <= e_out_j <= ENERGY_MAX_J
        and type(flags) is int
        and not flags & _COMMAND_BAD_FLAGS
        and type(session_id) is str
        and _is_valid_session_str(session_id)
    )


def _feedback_ok(
    session_id: object,
    seq: object,
    tick: object,
    t_s: object,
    wall_ns: object,
    ep: object,
    f_n: object,
    x_m: object,
    v_m_s: object,
    drawer_m: object,
    e_in_j: object,
    e_out_j: object,
    flags: object,
) -> bool:
    """Whether a feedback's fields are right as they stand; see :func:`_command_ok`."""
    return (
        type(seq) is int
        and type(tick) is int
        and type(wall_ns) is int
        and type(ep) is int
        and 0 <= (seq | tick | wall_ns | ep) <= INT_FIELD_MAX  # see _command_ok
        and type(t_s) is float
        and 0.0 <= t_s <= TIME_MAX_S
        and type(f_n) is float
        and _NEG_FORCE_LIMIT_N <= f_n <= FORCE_LIMIT_N
        and type(x_m) is float
        and _NEG_POSITION_LIMIT_M <= x_m <= POSITION_LIMIT_M
        and type(v_m_s) is float
        and _NEG_VELOCITY_LIMIT_M_S <= v_m_s <= VELOCITY_LIMIT_M_S
        and type(drawer_m) is float
        and _NEG_POSITION_LIMIT_M <= drawer_m <= POSITION_LIMIT_M
        and type(e_in_j) is float
        and 0.0 <= e_in_j <= ENERGY_MAX_J
        and type(e_out_j) is float
        and 0.0 <= e_out_j <= ENERGY_MAX_J
        and type(flags) is int
        and not flags & _FEEDBACK_BAD_FLAGS
        and type(session_id) is str
        and _is_valid_session_str(session_id)
    )


def _fast_command(obj: dict[Any, Any]) -> CommandMsg | None:
    """The command in an unpacked map that is right in every respect, else None (no raising).

    Exactly the expected number of keys, each found, means every key is one of the expected
    strings: the checks of :func:`_check_header` and the key set hold without a loop.
    """
    if len(obj) != _COMMAND_KEYS_N:
        return None
    try:
        version = obj["v"]
        msg_type = obj["type"]
        session_id = obj["sid"]
        seq = obj["seq"]
        tick = obj["tick"]
        t_s = obj["t_s"]
        wall_ns = obj["wall_ns"]
        ep = obj["ep"]
        x_m = obj["x_m"]
        v_m_s = obj["v_m_s"]
        e_in_j = obj["e_in_j"]
        e_out_j = obj["e_out_j"]
        flags = obj["flags"]
    except KeyError:
        return None
    if not (
        type(version) is int
        and version == SCHEMA_VERSION
        and type(msg_type) is str
        and msg_type == COMMAND_TYPE
        and _command_ok(session_id, seq, tick, t_s, wall_ns, ep, x_m, v_m_s, e_in_j, e_out_j, flags)
    ):
        return None
    return CommandMsg(
        SCHEMA_VERSION, session_id, seq, tick, t_s, wall_ns, x_m, v_m_s, e_in_j, e_out_j, flags, ep
    )


def _fast_feedback(obj: dict[Any, Any]) -> FeedbackMsg | None:
    """The feedback in an unpacked map that is right in every respect, else None.

    See :func:`_fast_command`.
    """
    if len(obj) != _FEEDBACK_KEYS_N:
        return None
    try:
        version = obj["v"]
        msg_type = obj["type"]
        session_id = obj["sid"]
        seq = obj["seq"]
        tick = obj["tick"]
        t_s = obj["t_s"]
        wall_ns = obj["wall_ns"]
        ep = obj["ep"]
        f_n = obj["f_n"]
        x_m = obj["x_m"]
        v_m_s = obj["v_m_s"]
        drawer_m = obj["drawer_m"]
        e_in_j = obj["e_in_j"]
        e_out_j = obj["e_out_j"]
        flags = obj["flags"]
    except KeyError:
        return None
    if not (
        type(version) is int
        and version == SCHEMA_VERSION
        and type(msg_type) is str
        and msg_type == FEEDBACK_TYPE
        and _feedback_ok(
            session_id,
            seq,
            tick,
            t_s,
            wall_ns,
            ep,
            f_n,
            x_m,
            v_m_s,
            drawer_m,
            e_in_j,
            e_out_j,
            flags,
        )
    ):
        return None
    return FeedbackMsg(
        SCHEMA_VERSION,
        session_id,
        seq,
        tick,
        t_s,
        wall_ns,
        f_n,
        x_m,
        v_m_s,
        drawer_m,
        e_in_j,
        e_out_j,
        flags,
        ep,
    )


def _check_command(obj: dict[Any, Any]) -> CommandMsg:
    """Validate an unpacked command map (version and type already checked) into a message."""
    try:
        session_id = obj["sid"]
        seq = obj["seq"]
        tick = obj["tick"]
        t_s = obj["t_s"]
        wall_ns = obj["wall_ns"]
        ep = obj["ep"]
        x_m = obj["x_m"]
        v_m_s = obj["v_m_s"]
        e_in_j = obj["e_in_j"]
        e_out_j = obj["e_out_j"]
        flags = obj["flags"]
    except KeyError:
        _raise_key_set(obj, _COMMAND_KEYS)
    if len(obj) != _COMMAND_KEYS_N:  # every expected key is there, so some are extra
        _raise_key_set(obj, _COMMAND_KEYS)
    if not _command_ok(session_id, seq, tick, t_s, wall_ns, ep, x_m, v_m_s, e_in_j, e_out_j, flags):
        # Slow path: find the first bad field (raises) or convert ints sent for floats.
        session_id = _check_session(session_id)
        (seq, tick, t_s, wall_ns, ep, x_m, v_m_s, e_in_j, e_out_j) = _check_numbers(
            obj, _COMMAND_SPECS
        )
        flags = _check_flags(flags, COMMAND_FLAGS_MASK)
    return CommandMsg(
        SCHEMA_VERSION, session_id, seq, tick, t_s, wall_ns, x_m, v_m_s, e_in_j, e_out_j, flags, ep
    )


def _check_feedback(obj: dict[Any, Any]) -> FeedbackMsg:
    """Validate an unpacked feedback map (version and type already checked) into a message."""
    try:
        session_id = obj["sid"]
        seq = obj["seq"]
        tick = obj["tick"]
        t_s = obj["t_s"]
        wall_ns = obj["wall_ns"]
        ep = obj["ep"]
        f_n = obj["f_n"]
        x_m = obj["x_m"]
        v_m_s = obj["v_m_s"]
        drawer_m = obj["drawer_m"]
        e_in_j = obj["e_in_j"]
        e_out_j = obj["e_out_j"]
        flags = obj["flags"]
    except KeyError:
        _raise_key_set(obj, _FEEDBACK_KEYS)
    if len(obj) != _FEEDBACK_KEYS_N:  # every expected key is there, so some are extra
        _raise_key_set(obj, _FEEDBACK_KEYS)
    if not _feedback_ok(
        session_id, seq, tick, t_s, wall_ns, ep, f_n, x_m, v_m_s, drawer_m, e_in_j, e_out_j, flags
    ):
        # Slow path: find the first bad field (raises) or convert ints sent for floats.
        session_id = _check_session(session_id)
        seq, tick, t_s, wall_ns, ep, f_n, x_m, v_m_s, drawer_m, e_in_j, e_out_j = _check_numbers(
            obj, _FEEDBACK_SPECS
        )
        flags = _check_flags(flags, FEEDBACK_FLAGS_MASK)
    return FeedbackMsg(
        SCHEMA_VERSION,
        session_id,
        seq,
        tick,
        t_s,
        wall_ns,
        f_n,
        x_m,
        v_m_s,
        drawer_m,
        e_in_j,
        e_out_j,
        flags,
        ep,
    )


def _check_numbers(obj: dict[Any, Any], specs: tuple[_FieldSpec, ...]) -> list[Any]:
    """Check the numeric fields of ``obj`` against ``specs``; return their values in order."""
    values: list[Any] = []
    append = values.append
    for key, kind, low, high, allowed in specs:
        raw = obj[key]
        value_type = type(raw)
        if kind == _FLOAT:
            if value_type is float:
                value = raw
            elif value_type is int:
                value = float(raw)  # msgpack ints are < 2**64: always representable
            else:
                raise MessageRejectedError(
                    RejectReason.BAD_FIELD,
                    f"{key} is a {value_type.__name__}",
                    field=key,
                    value=raw,
                    allowed=allowed,
                )
            if not low <= value <= high:  # also False for NaN
                if math.isfinite(value):
                    raise MessageRejectedError(
                        RejectReason.OUT_OF_RANGE,
                        f"{key} is out of range",
                        field=key,
                        value=raw,
                        allowed=allowed,
                    )
                raise MessageRejectedError(
                    RejectReason.NOT_FINITE,
                    f"{key} is not finite",
                    field=key,
                    value=raw,
                    allowed=allowed,
                )
        else:
            value = raw
            if value_type is not int:
                raise MessageRejectedError(
                    RejectReason.BAD_FIELD,
                    f"{key} is a {value_type.__name__}",
                    field=key,
                    value=raw,
                    allowed=allowed,
                )
            if not low <= value <= high:
                raise MessageRejectedError(
                    RejectReason.OUT_OF_RANGE,
                    f"{key} is out of range",
                    field=key,
                    value=raw,
                    allowed=allowed,
                )
        append(value)
    return values


@functools.lru_cache(maxsize=_SESSION_ID_MEMO_SIZE)
def _is_valid_session_str(value: str) -> bool:
    """:func:`is_valid_session_id` of a string, remembered: spares a regex match per message."""
    return is_valid_session_id(value)


def _check_session(value: object) -> str:
    """Check a session id field."""
    if not is_valid_session_id(value):
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            "malformed session id",
            field="sid",
            value=value,
            allowed=SESSION_ID_ALLOWED,
        )
    assert isinstance(value, str)  # for the type checker; is_valid_session_id proved it
    return value


def _check_flags(value: object, mask: int) -> int:
    """Check a flags field: an int with no bit outside ``mask``."""
    if type(value) is not int:
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            f"flags is a {type(value).__name__}",
            field="flags",
            value=value,
            allowed=f"int with bits in {mask:#x}",
        )
    if value < 0 or value & ~mask:
        raise MessageRejectedError(
            RejectReason.OUT_OF_RANGE,
            "flags has unknown bits",
            field="flags",
            value=value,
            allowed=f"int with bits in {mask:#x}",
        )
    return value


def _raise_key_set(obj: dict[Any, Any], expected: frozenset[str]) -> NoReturn:
    """Raise BAD_FIELD naming the missing and extra keys."""
    present = set(obj.keys())
    missing = sorted(expected - present)
    extra = sorted(repr(key) for key in present - expected)
    parts = []
    if missing:
        parts.append(f"missing {missing}")
    if extra:
        parts.append(f"extra [{', '.join(extra)}]")
    field = missing[0] if missing else extra[0]
    raise MessageRejectedError(
        RejectReason.BAD_FIELD,
        "wrong key set: " + "; ".join(parts),
        field=field,
        value=None,
        allowed=f"exactly the keys {sorted(expected)}",
    )


def _refuse_extension(code: int, data: bytes) -> NoReturn:
    """The ext_hook: every extension type is refused (``max_ext_len=0`` lets empty ones by)."""
    raise ValueError(f"extension type {code} is not allowed")


def _map_header_entries(data: Payload) -> int:
    """The entry count in the header of a msgpack map (the top-level object is a map)."""
    head = data[0]
    if 0x80 <= head <= 0x8F:
        return int(head & 0x0F)
    if head == 0xDE:
        return int.from_bytes(bytes(data[1:3]), "big")
    return int.from_bytes(bytes(data[1:5]), "big")  # 0xDF, the only other map header


def _to_float(key: str, value: object) -> float:
    """Convert a field to a wire float, refusing booleans and non-numbers."""
    if type(value) is float:  # the common case, without the slow ABC checks below
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            f"{key} is a {type(value).__name__}",
            field=key,
            value=value,
            allowed="a real number",
        )
    try:
        return float(value)
    except OverflowError as exc:
        raise MessageRejectedError(
            RejectReason.OUT_OF_RANGE,
            f"{key} does not fit a float",
            field=key,
            value=value,
            allowed="a finite float64",
        ) from exc


def _to_int(key: str, value: object) -> int:
    """Convert a field to a wire int, refusing booleans and non-integers."""
    if type(value) is int:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise MessageRejectedError(
            RejectReason.BAD_FIELD,
            f"{key} is a {type(value).__name__}",
            field=key,
            value=value,
            allowed="an integer",
        )
    return int(value)
