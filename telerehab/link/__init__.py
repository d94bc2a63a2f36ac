"""The link layer: messages, codec, keys, receiver, impairment, transports and endpoints."""

from telerehab.link.codec import decode, decode_command, decode_feedback, encode
from telerehab.link.endpoint import LinkEndpoint, Role
from telerehab.link.impairment import Impairment, ImpairmentConfig
from telerehab.link.keys import command_key, feedback_key, is_valid_session_id, validate_session_id
from telerehab.link.messages import (
    SCHEMA_VERSION,
    CommandFlags,
    CommandMsg,
    FeedbackFlags,
    FeedbackMsg,
    LinkMsg,
    MessageRejectedError,
    RejectReason,
)
from telerehab.link.receiver import DelayStats, LinkReceiver, LinkStats, ReceiverConfig
from telerehab.link.transport import (
    Congestion,
    InMemoryHub,
    InMemoryTransport,
    Subscription,
    Transport,
)
from telerehab.link.zenoh_transport import ZenohConfig, ZenohTransport, build_zenoh_config

__all__ = [
    "SCHEMA_VERSION",
    "CommandFlags",
    "CommandMsg",
    "Congestion",
    "DelayStats",
    "FeedbackFlags",
    "FeedbackMsg",
    "Impairment",
    "ImpairmentConfig",
    "InMemoryHub",
    "InMemoryTransport",
    "LinkEndpoint",
    "LinkMsg",
    "LinkReceiver",
    "LinkStats",
    "MessageRejectedError",
    "ReceiverConfig",
    "RejectReason",
    "Role",
    "Subscription",
    "Transport",
    "ZenohConfig",
    "ZenohTransport",
    "build_zenoh_config",
    "command_key",
    "decode",
    "decode_command",
    "decode_feedback",
    "encode",
    "feedback_key",
    "is_valid_session_id",
    "validate_session_id",
]
