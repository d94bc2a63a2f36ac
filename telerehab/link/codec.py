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

Every message type's layout, checks and decoding come from one table, :data:`_FIELDS` (wire
key, message attribute, kind, range, allowed-in-words), with :data:`_MESSAGES` (the keys each
type carries, in wire order). From it, at import, the struct layouts are precompiled and the
hot functions (:func:`encode`, :func:`decode_command`, :func:`decode_feedback` and their
helpers) are written as Python source and compiled once (:func:`_generate`): they run once or
twice per tick of a 1 kHz loop, where a loop over the fields would cost too much. When a
message is not right as it stands, the field-by-field checks of :mod:`._wire_checks` find
the first fault and raise its rejection.
"""

import functools
import linecache
import struct
from collections.abc import Callable
from typing import Any, Final, Literal, NamedTuple

import msgpack

from telerehab.link import _wire_checks
from telerehab.link._wire_checks import (
    FLOAT,
    INT,
    check_header,
    reject,
    to_float,
    to_int,
    unpack,
)
from telerehab.link.keys import is_valid_session_id
from telerehab.link.messages import (
    COMMAND_FLAGS_MASK,
    ENERGY_MAX_J,
    FEEDBACK_FLAGS_MASK,
    FORCE_LIMIT_N,
    INT_FIELD_MAX,
    POSITION_LIMIT_M,
    SCHEMA_VERSION,
    TIME_MAX_S,
    VELOCITY_LIMIT_M_S,
    CommandMsg,
    FeedbackMsg,
    LinkMsg,
    RejectReason,
)

MsgType = Literal["cmd", "fb"]
"""Value of the ``type`` key."""

Payload = bytes | bytearray | memoryview
"""What the decoders accept."""

COMMAND_TYPE: Final = "cmd"
FEEDBACK_TYPE: Final = "fb"


class _Field(NamedTuple):
    """One numeric wire field: its key (unit-suffixed), message attribute, kind and range."""

    key: str
    attr: str
    kind: int
    low: float
    high: float
    allowed: str


def _symmetric(limit: float) -> tuple[float, float, str]:
    return -limit, limit, f"number in [-{limit}, {limit}]"


_COUNTER: Final = (0, INT_FIELD_MAX, "int in [0, 2**63-1]")
_NON_NEGATIVE: Final = "finite number >= 0"
_FIELDS: Final = {
    field.key: field
    for field in (
        _Field("seq", "seq", INT, *_COUNTER),
        _Field("tick", "sender_tick", INT, *_COUNTER),
        _Field("t_s", "sender_time_s", FLOAT, 0.0, TIME_MAX_S, _NON_NEGATIVE),
        _Field("wall_ns", "sender_wall_time_ns", INT, *_COUNTER),
        _Field("ep", "epoch", INT, *_COUNTER),
        _Field("f_n", "force_n", FLOAT, *_symmetric(FORCE_LIMIT_N)),
        _Field("x_m", "position_m", FLOAT, *_symmetric(POSITION_LIMIT_M)),
        _Field("v_m_s", "velocity_m_s", FLOAT, *_symmetric(VELOCITY_LIMIT_M_S)),
        _Field("drawer_m", "drawer_position_m", FLOAT, *_symmetric(POSITION_LIMIT_M)),
        _Field("e_in_j", "energy_in_j", FLOAT, 0.0, ENERGY_MAX_J, _NON_NEGATIVE),
        _Field("e_out_j", "energy_out_j", FLOAT, 0.0, ENERGY_MAX_J, _NON_NEGATIVE),
    )
}
"""The numeric fields of both message types (the module docstring's table, ranges included)."""


class _Message(NamedTuple):
    """One message type: class, ``type`` value, flag mask, numeric wire keys in wire order.

    Every message also carries ``type``, ``v`` (``schema_version``) and ``sid`` (``session_id``)
    first and ``flags`` last. Derived: ``specs`` (the numeric fields), ``keys`` (the exact key
    set) and ``layout`` ((key, struct code) of the values after the session id).
    """

    cls: type[CommandMsg] | type[FeedbackMsg]
    wire_type: MsgType
    flags_mask: int
    numbers: tuple[str, ...]
    specs: tuple[_Field, ...] = ()
    keys: frozenset[str] = frozenset()
    layout: tuple[tuple[str, str], ...] = ()

    @classmethod
    def of(cls, msg_cls: type[CommandMsg] | type[FeedbackMsg], *args: Any) -> "_Message":
        """The message type with its derived fields."""
        m = cls(msg_cls, *args)
        specs = tuple(_FIELDS[key] for key in m.numbers)
        codes = tuple((f.key, "d" if f.kind == FLOAT else "Q") for f in specs)
        keys = frozenset(("type", "v", "sid", "flags", *m.numbers))
        return m._replace(specs=specs, keys=keys, layout=(*codes, ("flags", "B")))


_HEAD: Final = ("seq", "tick", "t_s", "wall_ns", "ep")
_MESSAGES: Final = (
    _Message.of(
        CommandMsg,
        COMMAND_TYPE,
        COMMAND_FLAGS_MASK,
        (*_HEAD, "x_m", "v_m_s", "e_in_j", "e_out_j"),
    ),
    _Message.of(
        FeedbackMsg,
        FEEDBACK_TYPE,
        FEEDBACK_FLAGS_MASK,
        (*_HEAD, "f_n", "x_m", "v_m_s", "drawer_m", "e_in_j", "e_out_j"),
    ),
)
"""The message types; :func:`_generate` checks each covers its class's fields exactly."""
_TYPES: Final = frozenset(m.wire_type for m in _MESSAGES)

# -- the fixed layout (see the module docstring) ----------------------------------------------
# A layout is the msgpack bytes of the map with the values cut out: a head (map header, type,
# version, "sid" and the session id's str header), the session id, then per field its key and
# type byte followed by the value, as struct codes: Q uint64, d float64, B a positive fixint
# (its own type byte; valid flags are < 0x80).
_TYPE_BYTES: Final = {"Q": b"\xcf", "d": b"\xcb", "B": b""}  # B: a positive fixint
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
    sizes = [(len(_key_bytes(key, code)), code) for key, code in fields]
    pack_fmt = f">{head_len}s{sid}" + "".join(f"{n}s{code}" for n, code in sizes)
    return pack_fmt, f">{head_len}x{sid}" + "".join(f"{n}x{code}" for n, code in sizes)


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


_Encoder = tuple[bytes, Callable[..., bytes]]
"""(head with the session id, pack) of one message type and one session id."""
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


# -- the generated functions ------------------------------------------------------------------
# Per message type ``t`` (its ``type`` value), with each field bound to a variable named as its
# wire key: _pack_t packs a valid message; _fast_t takes a map that is right in every respect
# (else None, never raising); _check_t validates a map whose version and type were checked,
# finding the first bad field with the checks of _wire_checks; _decode_t is decode_command or
# decode_feedback; encode dispatches on the class. Their fast paths share one boolean
# expression (_ok_expr): every field right as it stands, ints as int, floats as float, in range.


def _ok_expr(m: _Message, *, unpacked: bool) -> str:
    """Source of the fast predicate of a message type's fields.

    ``unpacked``: the values came from the struct, so their types are right, counters >= 0, and
    the session id is checked from its bytes ``sid`` (binding ``session_id``).
    """
    typed = "" if unpacked else "type({}) is {} and "
    # For ints, 0 <= a | b | c <= 2**63-1 exactly when each is (an OR is negative if any
    # operand is, and >= 2**63 if any is); unsigned struct codes are >= 0 already.
    counters = [f.key for f in m.specs if f.kind == INT and (f.low, f.high) == _COUNTER[:2]]
    terms = [] if unpacked else [f"type({k}) is int" for k in counters]
    terms.append(f"{'' if unpacked else '0 <= '}({' | '.join(counters)}) <= {INT_FIELD_MAX}")
    for f in m.specs:
        if f.key not in counters:  # False for NaN
            kind = "float" if f.kind == FLOAT else "int"
            terms.append(typed.format(f.key, kind) + f"{f.low!r} <= {f.key} <= {f.high!r}")
    # A negative flags value has bits outside every mask.
    terms.append(typed.format("flags", "int") + f"not flags & {~m.flags_mask}")
    if unpacked:
        terms.append("(session_id := _SESSIONS.get(sid) or _session_of(sid)) is not None")
    else:
        terms.append("type(session_id) is str and is_valid_session_str(session_id)")
    return "(\n        " + "\n        and ".join(terms) + "\n    )"


def _source(m: _Message) -> tuple[str, str]:
    """The generated functions of one message type, and its branch of :func:`encode`."""
    t, cls = m.wire_type, m.cls.__name__
    wire = ", ".join(m.numbers)  # numeric values in wire order
    by_attr = {f.attr: f.key for f in m.specs} | {"schema_version": "version"}
    own = ", ".join(by_attr.get(a, a) for a in m.cls._fields)  # the message's fields, in order
    new = f"_new_tuple({cls}, ({own.replace('version', 'SCHEMA_VERSION', 1)},))"
    packed = "pack(head, " + ", ".join(f"{k}_K, {k}" for k in (*m.numbers, "flags")) + ")"
    pack = f"head, pack = _ENCODERS_{t}.get(session_id) or _new_encoder_{t}(session_id)"
    lookups = "".join(f"        {k} = obj[{k!r}]\n" for k in m.numbers)
    ok = _ok_expr(m, unpacked=False)
    repacked = packed.replace("head, ", "head, sid, ", 1)
    template_ok = f"{repacked} == data and {_ok_expr(m, unpacked=True)}"
    functions = f"""
def _pack_{t}(msg):
    ({own},) = msg
    {pack}
    return {packed}


def _fast_{t}(obj):
    if len(obj) != {len(m.keys)}:
        return None
    try:
        version = obj["v"]
        msg_type = obj["type"]
        session_id = obj["sid"]
        flags = obj["flags"]
{lookups}    except KeyError:
        return None
    if not (
        type(version) is int and version == SCHEMA_VERSION
        and type(msg_type) is str and msg_type == {t!r}
        and {ok}
    ):
        return None
    return {new}


def _check_{t}(obj):
    try:
        session_id = obj["sid"]
        flags = obj["flags"]
{lookups}    except KeyError:
        raise_key_set(obj, _KEYS_{t})
    if len(obj) != {len(m.keys)}:  # every expected key is there, so some are extra
        raise_key_set(obj, _KEYS_{t})
    if not {ok}:
        # Slow path: find the first bad field (raises) or convert ints sent for floats.
        session_id = check_session(session_id)
        ({wire},) = check_numbers(obj, _SPECS_{t})
        flags = check_flags(flags, {m.flags_mask})
    return {new}


def _decode_{t}(data):
    if type(data) is bytes:
        layout = _LAYOUTS_{t}.get(len(data))
        if layout is not None:
            # The template path (module docstring): the unpacked values packed back give the
            # same bytes only if every constant byte is the layout's, so this is the map
            # msgpack would decode; struct's codes make the types right, leaving the ranges.
            head, pack, unpack_struct = layout
            (sid, {wire}, flags) = unpack_struct(data)
            if {template_ok}:
                return {new}
    obj = unpack(data)
    msg = _fast_{t}(obj)
    if msg is None:
        check_header(obj, {t!r}, _TYPES)
        msg = _check_{t}(obj)
    return msg
"""
    branch = f"""    if type(msg) is {cls}:
        ({own},) = msg
        if type(version) is int and version == SCHEMA_VERSION and {ok}:
            {pack}
            return {packed}
"""
    return functions, branch


_new_tuple: Final = tuple.__new__
"""Builds a message from a tuple in field order (spares the named tuple's Python ``__new__``)."""
_GENERATED_FILE: Final = f"<generated by {__name__}>"


def _generate() -> dict[str, Any]:
    """Write the hot functions' source from the tables, compile it once, return its namespace.

    The namespace starts as a copy of this module's and of :mod:`._wire_checks`; the source is
    registered with :mod:`linecache`, so tracebacks through it show its lines.
    """
    ns: dict[str, Any] = vars(_wire_checks) | globals()
    source, encode = "", "\ndef encode(msg):\n"
    for m in _MESSAGES:
        covered = {f.attr for f in m.specs} | {"schema_version", "session_id", "flags"}
        assert covered == set(m.cls._fields), f"{m.cls.__name__}: table does not match"
        t = m.wire_type
        encoders: dict[str, _Encoder] = {}
        ns |= {
            f"_ENCODERS_{t}": encoders,
            f"_new_encoder_{t}": functools.partial(
                _encoder, encoders=encoders, msg_type=t, fields=m.layout
            ),
            f"_LAYOUTS_{t}": _build_layouts(t, m.layout),
            f"_KEYS_{t}": m.keys,
            f"_SPECS_{t}": m.specs,
        }
        for key, code in m.layout:
            assert ns.setdefault(f"{key}_K", _key_bytes(key, code)) == _key_bytes(key, code)
        functions, branch = _source(m)
        source, encode = source + functions, encode + branch
    source += encode + "    return _encode_converted(msg)\n"
    linecache.cache[_GENERATED_FILE] = (len(source), None, source.splitlines(True), _GENERATED_FILE)
    exec(compile(source, _GENERATED_FILE, "exec"), ns)
    return ns


def _encode_converted(msg: LinkMsg) -> bytes:
    """Encode any message :func:`encode` accepts: convert every field, check the map, pack."""
    for m in _MESSAGES:
        if isinstance(msg, m.cls):
            break
    else:
        detail = f"cannot encode a {type(msg).__name__}"
        reject(RejectReason.WRONG_TYPE, detail, "CommandMsg or FeedbackMsg")
    version = to_int("v", msg.schema_version)
    wire: dict[str, object] = {"type": m.wire_type, "v": version, "sid": msg.session_id}
    for f in m.specs:
        wire[f.key] = (to_float if f.kind == FLOAT else to_int)(f.key, getattr(msg, f.attr))
    wire["flags"] = to_int("flags", msg.flags)
    if version != SCHEMA_VERSION:
        detail = f"cannot encode schema version {version}"
        reject(RejectReason.WRONG_VERSION, detail, str(SCHEMA_VERSION), "v", version)
    packed: bytes = _GEN[f"_pack_{m.wire_type}"](_GEN[f"_check_{m.wire_type}"](wire))
    return packed


def decode(data: Payload) -> LinkMsg:
    """Decode either message type, dispatching on the ``type`` key.

    Args:
        data: the received bytes.

    Returns:
        A :class:`CommandMsg` or a :class:`FeedbackMsg`.

    Raises:
        MessageRejectedError: as :func:`decode_command`; WRONG_TYPE if ``type`` is neither.
    """
    obj = unpack(data)
    check_header(obj, None, _TYPES)
    msg: LinkMsg = _GEN[f"_check_{obj['type']}"](obj)
    return msg


_GEN: Final = _generate()
"""The generated functions, by name."""


def _public(name: str, generated: str, doc: str) -> Any:
    """A generated function under its public name, with its docstring."""
    function = _GEN[generated]
    function.__name__ = function.__qualname__ = name
    function.__doc__ = doc
    return function


encode: Final[Callable[[LinkMsg], bytes]] = _public(
    "encode",
    "encode",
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
    """,
)

decode_command: Final[Callable[[Payload], CommandMsg]] = _public(
    "decode_command",
    "_decode_cmd",
    """Decode and validate a master→slave command.

    Args:
        data: the received bytes (``bytes``, ``bytearray`` or ``memoryview``).

    Returns:
        The command, known to obey every limit in ``messages.py``.

    Raises:
        MessageRejectedError: (a ``MessageError``) with ``reason`` UNDECODABLE, WRONG_VERSION,
            WRONG_TYPE, BAD_FIELD, NOT_FINITE or OUT_OF_RANGE; never anything else, whatever
            ``data`` holds.
    """,
)

decode_feedback: Final[Callable[[Payload], FeedbackMsg]] = _public(
    "decode_feedback",
    "_decode_fb",
    """Decode and validate a slave→master feedback message.

    Args:
        data: the received bytes (``bytes``, ``bytearray`` or ``memoryview``).

    Returns:
        The feedback, known to obey every limit in ``messages.py``.

    Raises:
        MessageRejectedError: as :func:`decode_command`.
    """,
)
