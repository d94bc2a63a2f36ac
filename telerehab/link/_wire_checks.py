"""The codec's field-by-field checks: each finds the first fault and raises its rejection.

The generated fast paths of :mod:`telerehab.link.codec` only say whether a message is right
as it stands; these run when it is not, to reject it with the reason, field and evidence of
the codec's documented order (or to convert ints sent for floats).
"""

import functools
import math
import numbers
from collections.abc import Collection, Iterable
from typing import Any, Final, NoReturn

import msgpack

from telerehab.link.keys import SESSION_ID_ALLOWED, is_valid_session_id
from telerehab.link.messages import (
    MAX_MESSAGE_BYTES,
    SCHEMA_VERSION,
    MessageRejectedError,
    RejectReason,
)

FLOAT: Final = 0
"""Kind of a float64 field (ints are accepted and converted, booleans never)."""
INT: Final = 1
"""Kind of an integer field."""
FieldSpec = tuple[str, str, int, float, float, str]
"""(wire key, message attribute, kind, low, high, allowed-in-words) of a numeric field."""
SESSION_ID_MEMO_SIZE: Final = 8
"""Session-id strings whose verdict is remembered (a link carries one or two)."""


def reject(
    reason: RejectReason,
    detail: str,
    allowed: str,
    field: str | None = None,
    value: object = None,
    cause: BaseException | None = None,
) -> NoReturn:
    """Raise the rejection, with the offending field and value if any (``cause``: chained)."""
    raise MessageRejectedError(reason, detail, field=field, value=value, allowed=allowed) from cause


_ONE_MAP: Final = "one msgpack map with string keys, each once"
_UNDECODABLE: Final = RejectReason.UNDECODABLE
_BAD_FIELD: Final = RejectReason.BAD_FIELD


def unpack(data: object) -> dict[Any, Any]:
    """Unpack bytes into one map with as many distinct keys as entries (else UNDECODABLE)."""
    if type(data) is not bytes and not isinstance(data, (bytes, bytearray, memoryview)):
        reject(_UNDECODABLE, f"payload is a {type(data).__name__}", "bytes")
    size = data.nbytes if type(data) is memoryview else len(data)
    if size > MAX_MESSAGE_BYTES:
        reject(_UNDECODABLE, f"payload is {size} bytes long", f"at most {MAX_MESSAGE_BYTES} bytes")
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
        reject(_UNDECODABLE, f"not valid msgpack: {exc}", "one msgpack map", cause=exc)
    if type(obj) is not dict:
        detail = f"top-level msgpack object is a {type(obj).__name__}"
        reject(_UNDECODABLE, detail, "one msgpack map")
    # A repeated key collapses into one dict entry (the last value wins, where another decoder
    # might keep the first): compare the map header's entry count with what was decoded.
    entries = _map_header_entries(data)
    if entries != len(obj):
        detail = f"the map holds {entries} entries but only {len(obj)} distinct keys"
        reject(_UNDECODABLE, detail, _ONE_MAP)
    return obj


def check_header(obj: dict[Any, Any], expected_type: str | None, types: Collection[str]) -> None:
    """Check that every key is a string, then ``v``, then ``type``, in the codec's order.

    The type must be ``expected_type``, or one of ``types`` if that is None.
    """
    for key in obj:
        if type(key) is not str:
            reject(_UNDECODABLE, f"a map key is a {type(key).__name__}", _ONE_MAP, value=key)
    version = obj.get("v")
    if type(version) is not int:
        detail = "schema version missing or not an int"
        reject(_BAD_FIELD, detail, f"int {SCHEMA_VERSION}", "v", version)
    if version != SCHEMA_VERSION:
        detail = f"schema version {version}"
        reject(RejectReason.WRONG_VERSION, detail, str(SCHEMA_VERSION), "v", version)
    msg_type = obj.get("type")
    either = '"cmd" or "fb"'
    if type(msg_type) is not str:
        detail = "message type missing or not a string"
        reject(_BAD_FIELD, detail, either, "type", msg_type)
    if expected_type is None:
        if msg_type not in types:
            detail = f"unknown message type {msg_type!r}"
            reject(RejectReason.WRONG_TYPE, detail, either, "type", msg_type)
    elif msg_type != expected_type:
        detail = f"expected a {expected_type!r} message"
        reject(RejectReason.WRONG_TYPE, detail, repr(expected_type), "type", msg_type)


def check_numbers(obj: dict[Any, Any], specs: Iterable[FieldSpec]) -> list[Any]:
    """Check the numeric fields of ``obj`` against ``specs``; return their values in order."""
    values: list[Any] = []
    for key, _, kind, low, high, allowed in specs:
        raw = obj[key]
        value_type = type(raw)
        if value_type is not int and (kind == INT or value_type is not float):
            reject(_BAD_FIELD, f"{key} is a {value_type.__name__}", allowed, key, raw)
        # msgpack ints are < 2**64: always representable as a float
        value = float(raw) if kind == FLOAT and value_type is int else raw
        if not low <= value <= high:  # also False for NaN
            if kind == FLOAT and not math.isfinite(value):
                reject(RejectReason.NOT_FINITE, f"{key} is not finite", allowed, key, raw)
            reject(RejectReason.OUT_OF_RANGE, f"{key} is out of range", allowed, key, raw)
        values.append(value)
    return values


@functools.lru_cache(maxsize=SESSION_ID_MEMO_SIZE)
def is_valid_session_str(value: str) -> bool:
    """:func:`is_valid_session_id` of a string, remembered: spares a regex match per message."""
    return is_valid_session_id(value)


def check_session(value: object) -> str:
    """Check a session id field."""
    if not is_valid_session_id(value):
        reject(_BAD_FIELD, "malformed session id", SESSION_ID_ALLOWED, "sid", value)
    assert isinstance(value, str)  # for the type checker; is_valid_session_id proved it
    return value


def check_flags(value: object, mask: int) -> int:
    """Check a flags field: an int with no bit outside ``mask``."""
    allowed = f"int with bits in {mask:#x}"
    if type(value) is not int:
        detail = f"flags is a {type(value).__name__}"
        reject(_BAD_FIELD, detail, allowed, "flags", value)
    if value < 0 or value & ~mask:
        reject(RejectReason.OUT_OF_RANGE, "flags has unknown bits", allowed, "flags", value)
    return value


def raise_key_set(obj: dict[Any, Any], expected: frozenset[str]) -> NoReturn:
    """Raise BAD_FIELD naming the missing and extra keys."""
    present = set(obj.keys())
    missing = sorted(expected - present)
    extra = sorted(repr(key) for key in present - expected)
    parts = [f"missing {missing}"] * bool(missing) + [f"extra [{', '.join(extra)}]"] * bool(extra)
    field = missing[0] if missing else extra[0]
    detail = "wrong key set: " + "; ".join(parts)
    reject(_BAD_FIELD, detail, f"exactly the keys {sorted(expected)}", field, None)


def _refuse_extension(code: int, data: bytes) -> NoReturn:
    """The ext_hook: every extension type is refused (``max_ext_len=0`` lets empty ones by)."""
    raise ValueError(f"extension type {code} is not allowed")


def _map_header_entries(data: bytes | bytearray | memoryview) -> int:
    """The entry count in the header of a msgpack map (the top-level object is a map)."""
    head = data[0]
    if 0x80 <= head <= 0x8F:
        return int(head & 0x0F)
    if head == 0xDE:
        return int.from_bytes(bytes(data[1:3]), "big")
    return int.from_bytes(bytes(data[1:5]), "big")  # 0xDF, the only other map header


def to_float(key: str, value: object) -> float:
    """Convert a field to a wire float, refusing booleans and non-numbers."""
    if type(value) is float:  # the common case, without the slow ABC checks below
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        reject(_BAD_FIELD, f"{key} is a {type(value).__name__}", "a real number", key, value)
    try:
        return float(value)
    except OverflowError as exc:
        detail = f"{key} does not fit a float"
        reject(RejectReason.OUT_OF_RANGE, detail, "a finite float64", key, value, exc)


def to_int(key: str, value: object) -> int:
    """Convert a field to a wire int, refusing booleans and non-integers."""
    if type(value) is int:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        reject(_BAD_FIELD, f"{key} is a {type(value).__name__}", "an integer", key, value)
    return int(value)
