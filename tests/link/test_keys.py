import pytest

from telerehab.errors import ConfigError
from telerehab.link.keys import command_key, feedback_key, is_valid_session_id, validate_session_id


def test_keys_are_built_from_the_session_id() -> None:
    assert command_key("s-1_A") == "telerehab/s-1_A/cmd"
    assert feedback_key("s-1_A") == "telerehab/s-1_A/fb"


@pytest.mark.parametrize("session_id", ["a", "A-b_9", "x" * 64])
def test_valid_session_ids(session_id: str) -> None:
    assert is_valid_session_id(session_id)
    assert validate_session_id(session_id) == session_id


@pytest.mark.parametrize(
    "session_id", ["", "x" * 65, "a/b", "a*", "a b", "é", "a$", "a\n", 7, None, b"abc"]
)
def test_invalid_session_ids_are_refused(session_id: object) -> None:
    assert not is_valid_session_id(session_id)
    with pytest.raises(ConfigError, match="allowed: 1-64 characters"):
        validate_session_id(session_id)  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        command_key(session_id)  # type: ignore[arg-type]
