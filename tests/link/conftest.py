"""Shared fixtures of the link tests: seeded generators, free ports, message factories."""

import socket
from collections.abc import Callable

import numpy as np
import pytest

from telerehab.link.messages import SCHEMA_VERSION, CommandFlags, CommandMsg, FeedbackMsg

SESSION_ID = "test-session_1"
WALL_T0_NS = 1_700_000_000_000_000_000


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.fixture
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port


def make_command(seq: int = 0, **overrides: object) -> CommandMsg:
    fields: dict[str, object] = {
        "schema_version": SCHEMA_VERSION,
        "session_id": SESSION_ID,
        "seq": seq,
        "sender_tick": seq,
        "sender_time_s": seq * 1e-3,
        "sender_wall_time_ns": WALL_T0_NS + seq * 1_000_000,
        "epoch": 12345,
        "position_m": 0.125,
        "velocity_m_s": -0.5,
        "energy_in_j": 1.5,
        "energy_out_j": 0.25,
        "flags": int(CommandFlags.ENABLE | CommandFlags.PASSIVITY),
    }
    fields.update(overrides)
    return CommandMsg(**fields)  # type: ignore[arg-type]


def make_feedback(seq: int = 0, **overrides: object) -> FeedbackMsg:
    fields: dict[str, object] = {
        "schema_version": SCHEMA_VERSION,
        "session_id": SESSION_ID,
        "seq": seq,
        "sender_tick": seq,
        "sender_time_s": seq * 1e-3,
        "sender_wall_time_ns": WALL_T0_NS + seq * 1_000_000,
        "epoch": 12345,
        "force_n": -12.5,
        "position_m": 0.125,
        "velocity_m_s": -0.5,
        "drawer_position_m": 0.3,
        "energy_in_j": 1.5,
        "energy_out_j": 0.25,
        "flags": 0,
    }
    fields.update(overrides)
    return FeedbackMsg(**fields)  # type: ignore[arg-type]


@pytest.fixture
def command_factory() -> Callable[..., CommandMsg]:
    return make_command


@pytest.fixture
def feedback_factory() -> Callable[..., FeedbackMsg]:
    return make_feedback
