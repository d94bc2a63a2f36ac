"""Typed, versioned link messages (master→slave command, slave→master feedback), their limits."""

import enum
from typing import Final, NamedTuple

from telerehab.errors import MessageError

SCHEMA_VERSION: Final = 1
"""Version of the wire schema described in ``codec.py``; bumped on any incompatible change."""

POSITION_LIMIT_M: Final = 2.0
"""Largest allowed |position| along the task axis, in [m] (master, slave and drawer)."""
VELOCITY_LIMIT_M_S: Final = 5.0
"""Largest allowed |velocity| along the task axis, in [m/s]."""
FORCE_LIMIT_N: Final = 1000.0
"""Largest allowed |interaction force| along the task axis, in [N]."""
ENERGY_MAX_J: Final = 1.7976931348623157e308
"""Energies must be finite and >= 0 [J]; this is the largest finite double."""
TIME_MAX_S: Final = 1.7976931348623157e308
"""Sender sim time must be finite and >= 0 [s]."""
INT_FIELD_MAX: Final = 2**63 - 1
"""Largest seq, tick and wall time [ns]: every integer field fits a signed 64-bit integer."""
MAX_MESSAGE_BYTES: Final = 1024
"""Longest accepted encoded message [bytes]; a valid one is about 170 bytes."""


class CommandFlags(enum.IntFlag):
    """Bit flags of a :class:`CommandMsg`; any other bit is rejected."""

    ENABLE = 1
    """The master asks the slave to follow it (off: the slave holds)."""
    PASSIVITY = 2
    """Time-domain passivity control is on; the energy fields are meaningful."""
    HOLD = 4
    """The operator asks for a hold (e.g. clutch pressed)."""


class FeedbackFlags(enum.IntFlag):
    """Bit flags of a :class:`FeedbackMsg`; any other bit is rejected."""

    SAFE_HOLD = 1
    """The slave's safety layer or watchdog holds the robot."""
    LIMIT_ACTIVE = 2
    """A position, velocity or force limit is clipping what the slave applies."""
    PASSIVITY = 4
    """The slave's passivity controller is on; the energy fields are meaningful."""
    RECORDING = 8
    """The slave is recording a demonstration."""


COMMAND_FLAGS_MASK: Final = int(CommandFlags.ENABLE | CommandFlags.PASSIVITY | CommandFlags.HOLD)
FEEDBACK_FLAGS_MASK: Final = int(
    FeedbackFlags.SAFE_HOLD
    | FeedbackFlags.LIMIT_ACTIVE
    | FeedbackFlags.PASSIVITY
    | FeedbackFlags.RECORDING
)


class RejectReason(enum.Enum):
    """Why a received message was rejected (a closed set; every rejection has exactly one)."""

    UNDECODABLE = "undecodable"
    """Not one msgpack map with string keys, trailing bytes, or longer than MAX_MESSAGE_BYTES."""
    WRONG_VERSION = "wrong_version"
    """The ``v`` field is an integer other than SCHEMA_VERSION."""
    WRONG_TYPE = "wrong_type"
    """The ``type`` field is a string other than the expected message type."""
    BAD_FIELD = "bad_field"
    """A field is missing, extra, or of the wrong type or shape (bools are not numbers)."""
    NOT_FINITE = "not_finite"
    """A float field is NaN or ±Inf."""
    OUT_OF_RANGE = "out_of_range"
    """A numeric field is outside its allowed range (or flags carry unknown bits)."""
    WRONG_SESSION = "wrong_session"
    """A well-formed message of another session (checked by the receiver)."""
    STALE_OR_REPLAYED = "stale_or_replayed"
    """seq <= the last accepted seq (a duplicate, a replay or an out-of-order arrival), or a
    message of a stream epoch that was already replaced."""
    FOREIGN_STREAM = "foreign_stream"
    """A message of another stream epoch while the current sender is still alive (a second
    sender on the key); a new epoch is taken over only after the current one fell silent."""


_VALUE_REPR_MAX_LEN: Final = 80


class MessageRejectedError(MessageError):
    """A link message was rejected; carries the reason and the evidence.

    Attributes:
        reason: why it was rejected.
        field: the offending field's wire key (None when the whole message is at fault).
        value: the offending value as received.
        allowed: what would have been accepted, in words.
    """

    def __init__(
        self,
        reason: RejectReason,
        detail: str,
        *,
        field: str | None = None,
        value: object = None,
        allowed: str = "",
    ) -> None:
        """Build the error.

        Args:
            reason: why the message was rejected.
            detail: one line saying what is wrong.
            field: the offending field's wire key, if any.
            value: the offending value, if any.
            allowed: what would have been accepted.
        """
        self.reason = reason
        self.field = field
        self.value = value
        self.allowed = allowed
        text = f"{reason.name}: {detail}"
        if field is not None:
            value_repr = repr(value)
            if len(value_repr) > _VALUE_REPR_MAX_LEN:
                value_repr = value_repr[:_VALUE_REPR_MAX_LEN] + "..."
            text += f" (field {field!r} = {value_repr})"
        if allowed:
            text += f"; allowed: {allowed}"
        super().__init__(text)


class CommandMsg(NamedTuple):
    """Master→slave command: what the therapist's device does along the task axis.

    An immutable named tuple (cheap to build once per tick; ``msg._replace(seq=...)`` makes a
    changed copy). Construction does not validate (so decoding stays fast);
    :func:`telerehab.link.codec.encode` validates before sending and the decoders validate on
    receipt, so a message obtained from ``decode_command`` is known to obey every limit below.

    Attributes:
        schema_version: wire schema version, SCHEMA_VERSION.
        session_id: session id, 1-64 characters of [A-Za-z0-9_-].
        seq: sequence number of this stream, starts at 0, +1 per message sent, in [0, 2**63-1].
        sender_tick: the sender's control-loop tick when it sent this, in [0, 2**63-1].
        sender_time_s: the sender's sim time at that tick, finite, >= 0 [s].
        sender_wall_time_ns: the sender's wall clock (``time.time_ns()``) at send [ns], >= 0.
        position_m: master device position along the task axis, already scaled to the slave's
            workspace, |x| <= POSITION_LIMIT_M [m].
        velocity_m_s: master device velocity along the task axis, |v| <= VELOCITY_LIMIT_M_S
            [m/s].
        energy_in_j: master port energy flowing in, for passivity control; 0 when off; finite,
            >= 0 [J].
        energy_out_j: master port energy flowing out; 0 when off; finite, >= 0 [J].
        flags: bits of :class:`CommandFlags`.
        epoch: the sender's stream epoch, drawn at random when the sending process starts its
            stream, in [0, 2**63-1]; a new epoch tells the receiver a restarted sender's
            ``seq`` starts again from 0.
    """

    schema_version: int
    session_id: str
    seq: int
    sender_tick: int
    sender_time_s: float
    sender_wall_time_ns: int
    position_m: float
    velocity_m_s: float
    energy_in_j: float
    energy_out_j: float
    flags: int
    epoch: int = 0


class FeedbackMsg(NamedTuple):
    """Slave→master feedback: the force the robot feels and where its end effector is.

    Construction does not validate; see :class:`CommandMsg`.

    Attributes:
        schema_version: wire schema version, SCHEMA_VERSION.
        session_id: session id, 1-64 characters of [A-Za-z0-9_-].
        seq: sequence number of this stream, starts at 0, +1 per message sent, in [0, 2**63-1].
        sender_tick: the sender's control-loop tick when it sent this, in [0, 2**63-1].
        sender_time_s: the sender's sim time at that tick, finite, >= 0 [s].
        sender_wall_time_ns: the sender's wall clock (``time.time_ns()``) at send [ns], >= 0.
        force_n: interaction force measured at the wrist sensor, along the task axis,
            |F| <= FORCE_LIMIT_N [N].
        position_m: slave end-effector position along the task axis, |x| <= POSITION_LIMIT_M
            [m].
        velocity_m_s: slave end-effector velocity along the task axis, |v| <= VELOCITY_LIMIT_M_S
            [m/s].
        drawer_position_m: drawer opening, |x| <= POSITION_LIMIT_M [m].
        energy_in_j: slave port energy flowing in; 0 when off; finite, >= 0 [J].
        energy_out_j: slave port energy flowing out; 0 when off; finite, >= 0 [J].
        flags: bits of :class:`FeedbackFlags`.
        epoch: the sender's stream epoch (see :class:`CommandMsg`).
    """

    schema_version: int
    session_id: str
    seq: int
    sender_tick: int
    sender_time_s: float
    sender_wall_time_ns: int
    force_n: float
    position_m: float
    velocity_m_s: float
    drawer_position_m: float
    energy_in_j: float
    energy_out_j: float
    flags: int
    epoch: int = 0


LinkMsg = CommandMsg | FeedbackMsg
"""Either message type."""
