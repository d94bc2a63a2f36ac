"""Malformed link messages of every kind, each labelled with the reason a receiver must give it.

Used to flood a receiver's key (integration tests, fuzzing, fault injection) and check that every
message is rejected for exactly the reason it was built for. The expectations are derived from the
documented wire format (``codec.py``) and receiver rules (``receiver.py``), not from their code,
so a disagreement is a bug in one or the other.
"""

import enum
import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import msgpack
import numpy as np

from telerehab.errors import ConfigError
from telerehab.link.codec import COMMAND_TYPE, FEEDBACK_TYPE, encode
from telerehab.link.keys import SESSION_ID_ALLOWED, SESSION_ID_MAX_LEN, is_valid_session_id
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


class MalformedKind(enum.Enum):
    """How a malformed message is broken; :attr:`expected` is the reason it must be rejected for."""

    GARBAGE = "garbage"
    """Random bytes that cannot be a msgpack map (the first byte is no map header)."""
    TRUNCATED = "truncated"
    """A strict prefix (possibly empty) of a valid message."""
    TRAILING_BYTES = "trailing_bytes"
    """A valid message followed by more bytes (junk, or a second valid message)."""
    OVERSIZED = "oversized"
    """Longer than MAX_MESSAGE_BYTES (a padded map, a long session id, or junk)."""
    NOT_A_MAP = "not_a_map"
    """Valid msgpack whose top-level object is no map (array, int, float, str, nil, bin...)."""
    NON_STRING_KEY = "non_string_key"
    """A message map with a key of type int, float, bool, nil, array or map (never bin, see the
    ``malformed`` tests: bin keys are not rejected as UNDECODABLE)."""
    EXTENSION_TYPE = "extension_type"
    """A msgpack extension type (incl. the timestamp), at the top level or as a field value."""
    WRONG_VERSION = "wrong_version"
    """An int ``v`` other than SCHEMA_VERSION (sometimes with a changed key set or type too,
    since the version is checked first)."""
    OTHER_MESSAGE_TYPE = "other_message_type"
    """A message of the other type on this key (feedback on the command key or vice versa)."""
    UNKNOWN_TYPE = "unknown_type"
    """A ``type`` string that is neither "cmd" nor "fb" (sometimes with an extra key too)."""
    MISSING_KEY = "missing_key"
    """One key of the message is missing (each key in turn, ``type`` and ``v`` included)."""
    EXTRA_KEY = "extra_key"
    """One key too many (e.g. a feedback-only key in a command, or an unknown string key)."""
    WRONG_FIELD_TYPE = "wrong_field_type"
    """One field of the wrong type: str, bool, array, nil, bin, or a float for an int field."""
    NESTED_MAP = "nested_map"
    """One field holds a map (empty, small, or a whole nested message)."""
    MALFORMED_SESSION_ID = "malformed_session_id"
    """A ``sid`` string that breaks the session-id rule (empty, too long, bad characters)."""
    NOT_FINITE = "not_finite"
    """NaN or ±Inf (float64 or float32, any NaN payload) in one float field, each in turn."""
    OUT_OF_RANGE = "out_of_range"
    """One numeric field just or far outside its range (negative counters, |x| > limit...)."""
    UNKNOWN_FLAG_BITS = "unknown_flag_bits"
    """``flags`` with a bit outside the message's mask, or negative."""
    WRONG_SESSION = "wrong_session"
    """A well-formed message of another valid session id (live epoch, a live-looking seq)."""
    REPLAYED = "replayed"
    """A byte-for-byte copy of the template, a message the receiver already accepted."""
    STALE_SEQ = "stale_seq"
    """A well-formed message of the live epoch with a seq <= the template's (new content)."""
    FOREIGN_STREAM = "foreign_stream"
    """A well-formed message of this session with a fresh epoch, as from a second sender."""

    @property
    def expected(self) -> RejectReason:
        """The reason a receiver must reject a message of this kind for."""
        return _EXPECTED[self]

    @property
    def needs_receiver(self) -> bool:
        """True if the codec accepts such a message and only a :class:`LinkReceiver` rejects it."""
        return self in RECEIVER_KINDS


_EXPECTED: Final[Mapping[MalformedKind, RejectReason]] = {
    MalformedKind.GARBAGE: RejectReason.UNDECODABLE,
    MalformedKind.TRUNCATED: RejectReason.UNDECODABLE,
    MalformedKind.TRAILING_BYTES: RejectReason.UNDECODABLE,
    MalformedKind.OVERSIZED: RejectReason.UNDECODABLE,
    MalformedKind.NOT_A_MAP: RejectReason.UNDECODABLE,
    MalformedKind.NON_STRING_KEY: RejectReason.UNDECODABLE,
    MalformedKind.EXTENSION_TYPE: RejectReason.UNDECODABLE,
    MalformedKind.WRONG_VERSION: RejectReason.WRONG_VERSION,
    MalformedKind.OTHER_MESSAGE_TYPE: RejectReason.WRONG_TYPE,
    MalformedKind.UNKNOWN_TYPE: RejectReason.WRONG_TYPE,
    MalformedKind.MISSING_KEY: RejectReason.BAD_FIELD,
    MalformedKind.EXTRA_KEY: RejectReason.BAD_FIELD,
    MalformedKind.WRONG_FIELD_TYPE: RejectReason.BAD_FIELD,
    MalformedKind.NESTED_MAP: RejectReason.BAD_FIELD,
    MalformedKind.MALFORMED_SESSION_ID: RejectReason.BAD_FIELD,
    MalformedKind.NOT_FINITE: RejectReason.NOT_FINITE,
    MalformedKind.OUT_OF_RANGE: RejectReason.OUT_OF_RANGE,
    MalformedKind.UNKNOWN_FLAG_BITS: RejectReason.OUT_OF_RANGE,
    MalformedKind.WRONG_SESSION: RejectReason.WRONG_SESSION,
    MalformedKind.REPLAYED: RejectReason.STALE_OR_REPLAYED,
    MalformedKind.STALE_SEQ: RejectReason.STALE_OR_REPLAYED,
    MalformedKind.FOREIGN_STREAM: RejectReason.FOREIGN_STREAM,
}

RECEIVER_KINDS: Final = frozenset(
    (
        MalformedKind.WRONG_SESSION,
        MalformedKind.REPLAYED,
        MalformedKind.STALE_SEQ,
        MalformedKind.FOREIGN_STREAM,
    )
)
"""Kinds that are well-formed for the codec; only a receiver's state rejects them."""


@dataclass(frozen=True, slots=True)
class MalformedMessage:
    """One malformed payload and what a receiver must do with it.

    Attributes:
        payload: the bytes to publish on the attacked key.
        kind: how it is broken.
        expected: the reason it must be rejected for (``kind.expected``).
        field: the wire key the rejection must name (``MessageRejectedError.field``), or None
            when the whole message is at fault (UNDECODABLE) or the key is reported in another
            form (an extra key).
    """

    payload: bytes
    kind: MalformedKind
    expected: RejectReason
    field: str | None = None


def generate_malformed(
    n: int,
    rng: np.random.Generator,
    *,
    session_id: str,
    template: CommandMsg | FeedbackMsg,
    kinds: Sequence[MalformedKind] | None = None,
) -> list[MalformedMessage]:
    """Build ``n`` malformed messages for the key the template's type is sent on.

    A :class:`CommandMsg` template attacks the command key (a ``LinkReceiver.for_commands``), a
    :class:`FeedbackMsg` template the feedback key. The kinds are cycled (from a random offset)
    then shuffled, so each appears ``n // len(kinds)`` or one more times: all of them when
    ``n >= len(kinds)``. Within a kind, the variants (which field, which bad value) are also
    cycled, so every field is hit once a kind has enough messages (at most 15 per kind for the
    per-field kinds; about 60 to cover every field-value pair).

    When the expectation is certain:

    - Codec kinds (not in :data:`RECEIVER_KINDS`): always, whatever the receiver's state. Every
      other part of the message is valid, so the codec fails at the intended check of its
      documented order. Those that parse as a map carry the live epoch and a seq just above
      the template's: a codec that let one through would have it accepted.
    - WRONG_SESSION: for any receiver of ``session_id``.
    - REPLAYED and STALE_SEQ: once the receiver has accepted a message of ``template.epoch``
      with a seq >= ``template.seq``, and as long as that epoch is its current (or a retired)
      one. A live stream only raises the receiver's last seq, so this stays true while the
      real sender runs. With a live sender, pass as template a message the receiver has
      certainly accepted, e.g. one observed on the key with its seq lowered by a margin
      (``observed._replace(seq=observed.seq - 1000)``).
    - FOREIGN_STREAM: while the receiver's current epoch is ``template.epoch`` and the real
      sender is alive: the message must arrive less than ``ReceiverConfig.takeover_silence_s``
      (on the receiver's clock, ``now_s``) after the receiver last accepted a message, and
      ``takeover_silence_s`` must be > 0. Otherwise the receiver takes the new epoch over, by
      design. The epoch is drawn uniformly from [1, 2**63-1] minus ``template.epoch``; it hits
      one of the <= 64 epochs a receiver remembers as retired (then STALE_OR_REPLAYED) with
      probability < 2**-56.

    None of these messages changes which valid messages the receiver accepts next: a rejection
    never moves its seq or epoch. STALE_SEQ and REPLAYED may mark sequence numbers in the replay
    window as seen, which only changes ``LinkStats.out_of_order``, not predicted here.

    Args:
        n: number of messages, >= 0.
        rng: the random generator (the output depends only on it and the arguments).
        session_id: the session of the attacked receiver; must be ``template.session_id``.
        template: a valid message of the receiver's current stream (its session, epoch and a
            seq it already accepted).
        kinds: the kinds to draw from (repeats weight a kind); all of :class:`MalformedKind`
            when None.

    Returns:
        The messages, in random order.

    Raises:
        ConfigError: if ``n`` is negative or not an int, ``rng`` is no ``np.random.Generator``,
            ``kinds`` is empty or holds a non-kind, the template is invalid, or ``session_id``
            is invalid or differs from the template's.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ConfigError(f"generate_malformed n={n!r} is invalid; allowed: an int >= 0")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"generate_malformed rng={rng!r} is not a numpy.random.Generator")
    chosen = tuple(MalformedKind) if kinds is None else tuple(kinds)
    if not chosen or not all(isinstance(kind, MalformedKind) for kind in chosen):
        raise ConfigError(
            f"generate_malformed kinds={kinds!r} is invalid; allowed: a non-empty sequence of "
            f"{', '.join(kind.name for kind in MalformedKind)}"
        )
    builder = _Builder(rng, session_id, template)
    offset = int(rng.integers(len(chosen)))
    cycled = [chosen[(offset + i) % len(chosen)] for i in range(n)]
    counts = dict.fromkeys(MalformedKind, 0)
    messages: list[MalformedMessage] = []
    for i in rng.permutation(n):
        kind = cycled[int(i)]
        messages.append(builder.build(kind, counts[kind]))
        counts[kind] += 1
    return messages


def expected_counts(messages: Iterable[MalformedMessage]) -> dict[RejectReason, int]:
    """Count the rejections the messages must cause, by reason.

    Args:
        messages: malformed messages.

    Returns:
        The count per reason, every reason present (zeros included), so it compares equal to
        ``dict(LinkStats.rejected)`` of a receiver that got exactly these rejections.
    """
    counts = dict.fromkeys(RejectReason, 0)
    for message in messages:
        counts[message.expected] += 1
    return counts


# -- the message types ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Bound:
    """A numeric wire field and its documented range (ints exact, floats for float fields)."""

    key: str
    is_float: bool
    low: int | float
    high: int | float


_HEADER_BOUNDS: Final = (
    _Bound("seq", False, 0, INT_FIELD_MAX),
    _Bound("tick", False, 0, INT_FIELD_MAX),
    _Bound("t_s", True, 0.0, TIME_MAX_S),
    _Bound("wall_ns", False, 0, INT_FIELD_MAX),
    _Bound("ep", False, 0, INT_FIELD_MAX),
)
_POSITION: Final = _Bound("x_m", True, -POSITION_LIMIT_M, POSITION_LIMIT_M)
_VELOCITY: Final = _Bound("v_m_s", True, -VELOCITY_LIMIT_M_S, VELOCITY_LIMIT_M_S)
_ENERGIES: Final = (
    _Bound("e_in_j", True, 0.0, ENERGY_MAX_J),
    _Bound("e_out_j", True, 0.0, ENERGY_MAX_J),
)
_FORCE: Final = _Bound("f_n", True, -FORCE_LIMIT_N, FORCE_LIMIT_N)
_DRAWER: Final = _Bound("drawer_m", True, -POSITION_LIMIT_M, POSITION_LIMIT_M)


@dataclass(frozen=True, slots=True)
class _Target:
    """What the attacked key expects, from the table in ``codec.py``."""

    msg_type: str
    other_type: str
    keys: tuple[str, ...]
    """Wire keys in table order."""
    numbers: tuple[_Bound, ...]
    """Numeric fields in table order (flags apart)."""
    flags_mask: int

    @property
    def float_keys(self) -> tuple[str, ...]:
        return tuple(bound.key for bound in self.numbers if bound.is_float)


_COMMAND_NUMBERS: Final = (*_HEADER_BOUNDS, _POSITION, _VELOCITY, *_ENERGIES)
_FEEDBACK_NUMBERS: Final = (*_HEADER_BOUNDS, _FORCE, _POSITION, _VELOCITY, _DRAWER, *_ENERGIES)
_COMMAND_TARGET: Final = _Target(
    COMMAND_TYPE,
    FEEDBACK_TYPE,
    ("type", "v", "sid", *(bound.key for bound in _COMMAND_NUMBERS), "flags"),
    _COMMAND_NUMBERS,
    COMMAND_FLAGS_MASK,
)
_FEEDBACK_TARGET: Final = _Target(
    FEEDBACK_TYPE,
    COMMAND_TYPE,
    ("type", "v", "sid", *(bound.key for bound in _FEEDBACK_NUMBERS), "flags"),
    _FEEDBACK_NUMBERS,
    FEEDBACK_FLAGS_MASK,
)

# -- fixed ingredients ----------------------------------------------------------------------

_MAP_LEAD_BYTES: Final = frozenset((*range(0x80, 0x90), 0xDE, 0xDF))
_NON_MAP_LEAD_BYTES: Final = bytes(b for b in range(256) if b not in _MAP_LEAD_BYTES)
_NEVER_USED_BYTE: Final = b"\xc1"
_SESSION_ALPHABET: Final = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-"
_TEXT_ALPHABET: Final = _SESSION_ALPHABET + " ./*$#?:\\\t\n\x00éü€漢"
_BAD_SESSION_CHARS: Final = " /*$.#?:\\\t\n\x00éü€漢"
_BAD_SESSION_IDS: Final = (
    "",
    "x" * (SESSION_ID_MAX_LEN + 1),
    "y" * 300,
    "a/b",
    "a b",
    "a*",
    "$x",
    "**",
    "abc\n",
    "é",
    "١٢٣",  # Arabic-Indic digits are no [0-9]
    "a.b",
)
_WRONG_VERSIONS: Final = (0, 2, 3, 127, 128, 255, 65536, -1, -(2**63), 2**63 - 1, 2**64 - 1)
_UNKNOWN_TYPES: Final = ("", "CMD", "Cmd", "FB", "cmd ", " cmd", "cmd\x00", "command", "fbk", "xyz")
_EXTRA_KEYS: Final = ("", "x", "X_M", "Seq", "seq ", " seq", "v2", "é", "type\x00", "pad", "ep_")
_NOT_NUMBERS: Final[tuple[object, ...]] = (
    "1",
    "",
    True,
    False,
    None,
    (),
    (1.0,),
    b"\x00" * 8,
)
_NOT_INTS: Final[tuple[object, ...]] = (*_NOT_NUMBERS, 1.0, 0.0, 0.5)
_NOT_VERSIONS: Final[tuple[object, ...]] = ("1", True, False, 1.0, None, b"\x01", (1,))
_NOT_TYPES: Final[tuple[object, ...]] = (1, 0.0, None, True, b"cmd", ("cmd",), b"fb")
_NOT_SESSIONS: Final[tuple[object, ...]] = (5, 1.5, None, True, b"session", ("a",))


def _raw_float64(bits: int) -> bytes:
    return b"\xcb" + bits.to_bytes(8, "big")


_NON_FINITE_ENCODINGS: Final = (
    b"\xcb" + struct.pack(">d", math.nan),
    b"\xcb" + struct.pack(">d", math.inf),
    b"\xcb" + struct.pack(">d", -math.inf),
    b"\xca" + struct.pack(">f", math.nan),
    b"\xca" + struct.pack(">f", math.inf),
    b"\xca" + struct.pack(">f", -math.inf),
    _raw_float64(0xFFF8_0000_0000_0000),  # negative quiet NaN
    _raw_float64(0x7FF0_0000_0000_0001),  # signalling NaN
    _raw_float64(0x7FFF_FFFF_FFFF_FFFF),  # NaN with every payload bit set
)
_SMALLEST_SUBNORMAL: Final = 5e-324


def _pack(obj: object) -> bytes:
    packed: bytes = msgpack.packb(obj, use_bin_type=True)
    return packed


def _map_header(size: int) -> bytes:
    if size < 16:
        return bytes((0x80 | size,))
    if size < 2**16:
        return b"\xde" + size.to_bytes(2, "big")
    return b"\xdf" + size.to_bytes(4, "big")


def _pack_entries(entries: Sequence[tuple[bytes, bytes]]) -> bytes:
    """Pack a map from already packed keys and values (which ``msgpack.packb`` could refuse)."""
    return _map_header(len(entries)) + b"".join(key + value for key, value in entries)


def _pack_with_raw(wire: Mapping[str, object], key: str, raw_value: bytes) -> bytes:
    """Pack ``wire`` with the value of ``key`` replaced by the packed bytes ``raw_value``."""
    return _pack_entries([(_pack(k), raw_value if k == key else _pack(v)) for k, v in wire.items()])


def _padded_to(build: Callable[[int], bytes], size: int) -> bytes:
    """Call ``build(pad)`` with the pad length that makes its result exactly ``size`` bytes."""
    pad = size
    for _ in range(8):
        payload = build(pad)
        if len(payload) == size:
            return payload
        pad = max(0, pad + size - len(payload))
    raise RuntimeError(f"cannot pad a payload to {size} bytes")  # a header-size bug here


# -- the builder ----------------------------------------------------------------------------


class _Builder:
    """Builds the messages of each kind from a validated template."""

    def __init__(
        self, rng: np.random.Generator, session_id: str, template: CommandMsg | FeedbackMsg
    ) -> None:
        if not isinstance(template, (CommandMsg, FeedbackMsg)):
            raise ConfigError(
                f"generate_malformed template={template!r} is invalid; allowed: a CommandMsg "
                "or a FeedbackMsg"
            )
        if not is_valid_session_id(session_id):
            raise ConfigError(
                f"generate_malformed session_id={session_id!r} is invalid; allowed: "
                f"{SESSION_ID_ALLOWED}"
            )
        if template.session_id != session_id:
            raise ConfigError(
                f"generate_malformed template.session_id={template.session_id!r} differs from "
                f"session_id={session_id!r}; allowed: the attacked receiver's session"
            )
        try:
            self._template_payload = encode(template)
        except MessageRejectedError as error:
            message = f"generate_malformed template is not a valid message: {error}"
            raise ConfigError(message) from error
        self._rng = rng
        self._session_id = session_id
        self._template = template
        self._target = _COMMAND_TARGET if isinstance(template, CommandMsg) else _FEEDBACK_TARGET
        self._build: Mapping[MalformedKind, Callable[[int], tuple[bytes, str | None]]] = {
            MalformedKind.GARBAGE: self._garbage,
            MalformedKind.TRUNCATED: self._truncated,
            MalformedKind.TRAILING_BYTES: self._trailing_bytes,
            MalformedKind.OVERSIZED: self._oversized,
            MalformedKind.NOT_A_MAP: self._not_a_map,
            MalformedKind.NON_STRING_KEY: self._non_string_key,
            MalformedKind.EXTENSION_TYPE: self._extension_type,
            MalformedKind.WRONG_VERSION: self._wrong_version,
            MalformedKind.OTHER_MESSAGE_TYPE: self._other_message_type,
            MalformedKind.UNKNOWN_TYPE: self._unknown_type,
            MalformedKind.MISSING_KEY: self._missing_key,
            MalformedKind.EXTRA_KEY: self._extra_key,
            MalformedKind.WRONG_FIELD_TYPE: self._wrong_field_type,
            MalformedKind.NESTED_MAP: self._nested_map,
            MalformedKind.MALFORMED_SESSION_ID: self._malformed_session_id,
            MalformedKind.NOT_FINITE: self._not_finite,
            MalformedKind.OUT_OF_RANGE: self._out_of_range,
            MalformedKind.UNKNOWN_FLAG_BITS: self._unknown_flag_bits,
            MalformedKind.WRONG_SESSION: self._wrong_session,
            MalformedKind.REPLAYED: self._replayed,
            MalformedKind.STALE_SEQ: self._stale_seq,
            MalformedKind.FOREIGN_STREAM: self._foreign_stream,
        }

    def build(self, kind: MalformedKind, index: int) -> MalformedMessage:
        """Build the ``index``-th message of ``kind`` (the index picks the variant)."""
        payload, field = self._build[kind](index)
        return MalformedMessage(payload, kind, kind.expected, field)

    # -- random ingredients -----------------------------------------------------------------

    def _int(self, low: int, high: int) -> int:
        """A random int in [low, high], any size (slightly biased, which does not matter)."""
        return low + int.from_bytes(self._rng.bytes(16), "big") % (high - low + 1)

    def _pick(self, options: Sequence[Any]) -> Any:
        return options[int(self._rng.integers(len(options)))]

    def _text(self, max_len: int) -> str:
        length = int(self._rng.integers(max_len + 1))
        return "".join(self._pick(_TEXT_ALPHABET) for _ in range(length))

    def _session(self, min_len: int = 1) -> str:
        length = int(self._rng.integers(min_len, SESSION_ID_MAX_LEN + 1))
        return "".join(self._pick(_SESSION_ALPHABET) for _ in range(length))

    def _live_seq(self) -> int:
        """A seq just above the template's: what the live sender sends next."""
        return min(self._template.seq + int(self._rng.integers(1, 1000)), INT_FIELD_MAX)

    def _fresh_epoch(self) -> int:
        """An epoch the live sender does not use: random in [1, 2**63-1], not the template's."""
        while True:
            epoch = self._int(1, INT_FIELD_MAX)
            if epoch != self._template.epoch:
                return epoch

    def _message(
        self, *, seq: int | None = None, epoch: int | None = None, session_id: str | None = None
    ) -> LinkMsg:
        """A valid message of the live stream (or the given seq, epoch, session), new content."""
        return self._make(self._target.msg_type, seq, epoch, session_id)

    def _make(
        self, msg_type: str, seq: int | None, epoch: int | None, session_id: str | None
    ) -> LinkMsg:
        rng = self._rng
        t = self._template
        sid = self._session_id if session_id is None else session_id
        seq = self._live_seq() if seq is None else seq
        epoch = t.epoch if epoch is None else epoch
        x_m = float(rng.uniform(-POSITION_LIMIT_M, POSITION_LIMIT_M))
        v_m_s = float(rng.uniform(-VELOCITY_LIMIT_M_S, VELOCITY_LIMIT_M_S))
        e_in_j, e_out_j = (float(e) for e in rng.uniform(0.0, 10.0, size=2))
        if msg_type == COMMAND_TYPE:
            flags = int(rng.integers(COMMAND_FLAGS_MASK + 1))
            return CommandMsg(
                schema_version=SCHEMA_VERSION,
                session_id=sid,
                seq=seq,
                sender_tick=t.sender_tick,
                sender_time_s=t.sender_time_s,
                sender_wall_time_ns=t.sender_wall_time_ns,
                position_m=x_m,
                velocity_m_s=v_m_s,
                energy_in_j=e_in_j,
                energy_out_j=e_out_j,
                flags=flags,
                epoch=epoch,
            )
        f_n = float(rng.uniform(-FORCE_LIMIT_N, FORCE_LIMIT_N))
        drawer_m = float(rng.uniform(-POSITION_LIMIT_M, POSITION_LIMIT_M))
        flags = int(rng.integers(FEEDBACK_FLAGS_MASK + 1))
        return FeedbackMsg(
            schema_version=SCHEMA_VERSION,
            session_id=sid,
            seq=seq,
            sender_tick=t.sender_tick,
            sender_time_s=t.sender_time_s,
            sender_wall_time_ns=t.sender_wall_time_ns,
            force_n=f_n,
            position_m=x_m,
            velocity_m_s=v_m_s,
            drawer_position_m=drawer_m,
            energy_in_j=e_in_j,
            energy_out_j=e_out_j,
            flags=flags,
            epoch=epoch,
        )

    def _payload(self) -> bytes:
        """A valid payload of the live stream."""
        return encode(self._message())

    def _wire(self) -> dict[str, Any]:
        """A valid wire map of the live stream, to be broken."""
        wire: dict[str, Any] = msgpack.unpackb(self._payload(), raw=False)
        return wire

    # -- UNDECODABLE ------------------------------------------------------------------------

    def _garbage(self, index: int) -> tuple[bytes, str | None]:
        # Without a map header first, the bytes are invalid msgpack, a non-map, or a non-map
        # followed by extra data: UNDECODABLE in every case.
        rng = self._rng
        variant = index % 3
        if variant == 0:
            length = int(rng.integers(1, 257))
            lead = self._pick(_NON_MAP_LEAD_BYTES)
            return bytes((lead,)) + rng.bytes(length - 1), None
        if variant == 1:  # text (ASCII is never a map header), possibly empty
            length = int(rng.integers(0, 129))
            return bytes(int(b) for b in rng.integers(0x20, 0x7F, size=length)), None
        return _NEVER_USED_BYTE + rng.bytes(int(rng.integers(0, 64))), None

    def _truncated(self, index: int) -> tuple[bytes, str | None]:
        # A map header promises entries a strict prefix lacks: incomplete input.
        payload = self._payload()
        variant = index % 3
        if variant == 0:
            cut = len(payload) - 1
        elif variant == 1:
            cut = int(self._rng.integers(1, len(payload) - 1))
        else:
            cut = int(self._rng.integers(0, len(payload) // 2 + 1))
        return payload[:cut], None

    def _trailing_bytes(self, index: int) -> tuple[bytes, str | None]:
        payload = self._payload()
        variant = index % 3
        if variant == 0:
            return payload + self._rng.bytes(int(self._rng.integers(1, 17))), None
        if variant == 1:  # two messages coalesced into one payload
            return payload + self._payload(), None
        return payload + self._pick((b"\x00", b"\xc0", b"\x80", b"\xc1")), None

    def _oversized(self, index: int) -> tuple[bytes, str | None]:
        # The length is checked before anything else, so the rest may be anything.
        rng = self._rng
        if (index // 4) % 2 == 0:
            size = MAX_MESSAGE_BYTES + 1
        else:
            size = int(rng.integers(MAX_MESSAGE_BYTES + 2, 8 * MAX_MESSAGE_BYTES))
        variant = index % 4
        if variant == 0:  # a message padded by one extra key
            wire = self._wire()
            return _padded_to(lambda pad: _pack({**wire, "pad": bytes(pad)}), size), None
        if variant == 1:  # a message with a huge session id
            wire = self._wire()
            return _padded_to(lambda pad: _pack({**wire, "sid": "s" * pad}), size), None
        if variant == 2:  # a message followed by filler
            payload = self._payload()
            return payload + bytes(size - len(payload)), None
        return rng.bytes(size), None

    def _not_a_map(self, index: int) -> tuple[bytes, str | None]:
        rng = self._rng
        wire = self._wire()
        options: tuple[Callable[[], object], ...] = (
            lambda: list(wire.values()),
            lambda: [[key, value] for key, value in wire.items()],
            lambda: [wire],
            lambda: self._int(-(2**63), 2**64 - 1),
            lambda: float(rng.normal() * 1e3),
            lambda: self._text(32),
            lambda: None,
            lambda: bool(rng.integers(2)),
            lambda: rng.bytes(int(rng.integers(0, 64))),
            lambda: [],
            lambda: self._payload(),  # a valid message wrapped in a bin
        )
        return _pack(options[index % len(options)]()), None

    def _non_string_key(self, index: int) -> tuple[bytes, str | None]:
        # Only str and bin keys pass msgpack's strict_map_key; bin keys are not used here.
        rng = self._rng
        bad_keys: tuple[Callable[[], bytes], ...] = (
            lambda: _pack(int(rng.integers(0, 128))),
            lambda: _pack(self._int(-(2**63), -1)),
            lambda: _pack(float(rng.normal())),
            lambda: _pack(bool(rng.integers(2))),
            lambda: _pack(None),
            lambda: _pack([1, "seq"]),
            lambda: _pack({"a": 1}),  # unhashable
        )
        key_bytes = bad_keys[index % len(bad_keys)]()
        entries = [(_pack(key), _pack(value)) for key, value in self._wire().items()]
        if (index // len(bad_keys)) % 2 == 0:  # replaces a key
            at = (index // (2 * len(bad_keys))) % len(entries)
            entries[at] = (key_bytes, entries[at][1])
        else:  # one entry more
            entries.insert(int(rng.integers(len(entries) + 1)), (key_bytes, _pack(1)))
        return _pack_entries(entries), None

    def _extension_type(self, index: int) -> tuple[bytes, str | None]:
        rng = self._rng
        # At least one data byte: a zero-length extension passes max_ext_len=0 (see the tests).
        data = rng.bytes(int(rng.integers(1, 17)))
        ext = _pack(msgpack.ExtType(int(rng.integers(0, 128)), data))
        timestamp = b"\xd6\xff" + rng.bytes(4)  # fixext 4 of type -1
        variant = index % 4
        if variant == 0:
            return ext, None
        if variant == 1:
            return timestamp, None
        keys = self._target.keys
        key = "t_s" if variant == 2 else keys[(index // 4) % len(keys)]
        return _pack_with_raw(self._wire(), key, timestamp if variant == 2 else ext), None

    # -- WRONG_VERSION, WRONG_TYPE ----------------------------------------------------------

    def _wrong_version(self, index: int) -> tuple[bytes, str | None]:
        wire = self._wire()
        if index % 5 < 4:
            wire["v"] = _WRONG_VERSIONS[(index // 5) % len(_WRONG_VERSIONS)]
        else:
            while (version := self._int(-(2**63), 2**64 - 1)) == SCHEMA_VERSION:
                pass
            wire["v"] = version
        variant = index % 4
        if variant == 1:  # a future schema with a new key
            wire["new_field"] = 1.0
        elif variant == 2:  # and without an old one
            del wire[self._pick(self._target.keys[3:])]
        elif variant == 3:  # and a new type: the version comes first
            wire["type"] = self._pick(_UNKNOWN_TYPES)
        return _pack(wire), "v"

    def _other_message_type(self, index: int) -> tuple[bytes, str | None]:
        if index % 2 == 0:  # a genuine message of the other type (e.g. feedback on the cmd key)
            return encode(self._make(self._target.other_type, None, None, None)), "type"
        wire = self._wire()
        wire["type"] = self._target.other_type
        return _pack(wire), "type"

    def _unknown_type(self, index: int) -> tuple[bytes, str | None]:
        if index % 3 < 2:
            msg_type = _UNKNOWN_TYPES[(index // 3) % len(_UNKNOWN_TYPES)]
        else:
            while (msg_type := self._text(12)) in (COMMAND_TYPE, FEEDBACK_TYPE):
                pass
        wire = self._wire()
        wire["type"] = msg_type
        if index % 2 == 1:  # the type is checked before the key set
            wire["extra"] = 0
        return _pack(wire), "type"

    # -- BAD_FIELD ----------------------------------------------------------------------------

    def _missing_key(self, index: int) -> tuple[bytes, str | None]:
        keys = self._target.keys
        key = keys[index % len(keys)]
        wire = self._wire()
        del wire[key]
        return _pack(wire), key

    def _extra_key(self, index: int) -> tuple[bytes, str | None]:
        keys = self._target.keys
        other_only = tuple(k for k in _FEEDBACK_TARGET.keys if k not in keys)
        candidates = other_only + _EXTRA_KEYS
        if index % 4 < 3:
            key = candidates[index % len(candidates)]
        else:
            while (key := self._text(8)) in keys:
                pass
        wire = self._wire()
        wire[key] = self._pick((0, 0.0, 1.5, "x", None))
        return _pack(wire), None

    def _wrong_field_type(self, index: int) -> tuple[bytes, str | None]:
        keys = self._target.keys
        key = keys[index % len(keys)]
        if key == "type":
            values = _NOT_TYPES
        elif key == "v":
            values = _NOT_VERSIONS
        elif key == "sid":
            values = _NOT_SESSIONS
        elif key in self._target.float_keys:
            values = _NOT_NUMBERS  # ints are allowed where a float is expected
        else:
            values = _NOT_INTS  # seq, tick, wall_ns, ep, flags
        wire = self._wire()
        wire[key] = values[(index // len(keys)) % len(values)]
        return _pack(wire), key

    def _nested_map(self, index: int) -> tuple[bytes, str | None]:
        keys = self._target.keys
        key = keys[index % len(keys)]
        wire = self._wire()
        nested: tuple[object, ...] = ({}, {key: wire[key]}, self._wire(), {"a": {"b": {"c": 1}}})
        wire[key] = nested[(index // len(keys)) % len(nested)]
        return _pack(wire), key

    def _malformed_session_id(self, index: int) -> tuple[bytes, str | None]:
        if index % 2 == 0:
            sid = _BAD_SESSION_IDS[(index // 2) % len(_BAD_SESSION_IDS)]
        else:  # a valid-looking id with one bad character inserted
            valid = self._session()[: SESSION_ID_MAX_LEN - 1]
            at = int(self._rng.integers(len(valid) + 1))
            sid = valid[:at] + self._pick(_BAD_SESSION_CHARS) + valid[at:]
        wire = self._wire()
        wire["sid"] = sid
        return _pack(wire), "sid"

    # -- NOT_FINITE, OUT_OF_RANGE -------------------------------------------------------------

    def _not_finite(self, index: int) -> tuple[bytes, str | None]:
        keys = self._target.float_keys
        key = keys[index % len(keys)]
        raw = _NON_FINITE_ENCODINGS[(index // len(keys)) % len(_NON_FINITE_ENCODINGS)]
        return _pack_with_raw(self._wire(), key, raw), key

    def _out_of_range(self, index: int) -> tuple[bytes, str | None]:
        bounds = self._target.numbers
        bound = bounds[index % len(bounds)]
        values = self._out_of_range_values(bound)
        wire = self._wire()
        wire[bound.key] = values[(index // len(bounds)) % len(values)]
        return _pack(wire), bound.key

    def _out_of_range_values(self, bound: _Bound) -> tuple[int | float, ...]:
        rng = self._rng
        if not bound.is_float:  # [0, 2**63-1]; msgpack ints span [-(2**63), 2**64-1]
            return (
                -1,
                -(2**63),
                2**63,
                2**64 - 1,
                self._int(-(2**63), -1),
                self._int(2**63, 2**64 - 1),
            )
        if bound.low == 0.0:  # [0, largest double]: only negative numbers are out
            return (
                -_SMALLEST_SUBNORMAL,
                -1e-12,
                -1.0,
                -ENERGY_MAX_J,
                -1,
                -(2**63),
                -float(rng.uniform(1e-9, 1e6)),
            )
        limit = float(bound.high)  # [-limit, limit]
        above = math.nextafter(limit, math.inf)
        beyond = float(rng.uniform(limit, 1e6 * limit))
        return (
            above,
            -above,
            beyond if beyond > limit else 2.0 * limit,
            -2.0 * limit,
            1e308,
            -ENERGY_MAX_J,
            math.floor(limit) + 1,  # an int where a float is expected
            -(math.floor(limit) + 1),
            2**64 - 1,
            -(2**63),
        )

    def _unknown_flag_bits(self, index: int) -> tuple[bytes, str | None]:
        mask = self._target.flags_mask
        low_bit = mask.bit_length()
        random_bit = 1 << int(self._rng.integers(low_bit, 64))
        values = (
            mask + 1,
            random_bit,
            mask | random_bit,
            1 << 63,
            2**64 - 1,
            -1,
            -(2**63),
            self._int(-(2**63), -1),
        )
        wire = self._wire()
        wire["flags"] = values[index % len(values)]
        return _pack(wire), "flags"

    # -- receiver kinds: well-formed messages -------------------------------------------------

    def _wrong_session(self, index: int) -> tuple[bytes, str | None]:
        own = self._session_id
        variant = index % 4
        if variant == 0:
            sid = own.swapcase()
        elif variant == 1:
            sid = own + "x" if len(own) < SESSION_ID_MAX_LEN else own[:-1]
        elif variant == 2:
            at = int(self._rng.integers(len(own)))
            sid = own[:at] + self._pick(_SESSION_ALPHABET) + own[at + 1 :]
        else:
            sid = self._session()
        while not is_valid_session_id(sid) or sid == own:
            sid = self._session()
        return encode(self._message(session_id=sid)), "sid"

    def _replayed(self, index: int) -> tuple[bytes, str | None]:
        return self._template_payload, "seq"

    def _stale_seq(self, index: int) -> tuple[bytes, str | None]:
        last = self._template.seq
        variant = index % 5
        if variant == 0:
            seq = last  # same seq, new content
        elif variant == 1:
            seq = 0
        elif variant == 2:
            seq = max(0, last - 1)
        elif variant == 3:
            seq = self._int(0, last)
        else:  # far below, out of any replay window
            seq = max(0, last - self._int(1000, 10**6))
        return encode(self._message(seq=seq)), "seq"

    def _foreign_stream(self, index: int) -> tuple[bytes, str | None]:
        variant = index % 4
        if variant == 0:
            seq = 0  # a restarted sender
        elif variant == 1:
            seq = min(self._template.seq + 1, INT_FIELD_MAX)  # a clone of the live sender
        elif variant == 2:
            seq = self._live_seq()
        else:
            seq = self._int(0, INT_FIELD_MAX)
        return encode(self._message(seq=seq, epoch=self._fresh_epoch())), "ep"
