"""The codec against golden outcomes recorded before it was generated from one field table.

Every encoded byte and every rejection (reason, field, wording) must be what the hand-written
codec gave; see :mod:`tests.link.golden`.
"""

from typing import Any

import pytest

from telerehab.link.codec import decode, decode_command, decode_feedback, encode
from tests.link.golden import _outcome, encode_cases, load_golden


@pytest.fixture(scope="module")
def golden() -> dict[str, Any]:
    return load_golden()


def test_encodings_are_the_golden_bytes(golden: dict[str, Any]) -> None:
    cases = encode_cases()
    assert len(cases) == len(golden["encode"])
    for i, (case, expected) in enumerate(zip(cases, golden["encode"], strict=True)):
        assert _outcome(encode, case) == expected, f"case {i}: {case!r}"


@pytest.mark.parametrize("wrap", [bytes, bytearray, memoryview])
def test_decodings_are_the_golden_outcomes(golden: dict[str, Any], wrap: type) -> None:
    decoders = {"command": decode_command, "feedback": decode_feedback, "any": decode}
    for i, entry in enumerate(golden["decode"]):
        payload = wrap(bytes.fromhex(entry["payload"]))
        for name, fn in decoders.items():
            assert _outcome(fn, payload) == entry[name], f"payload {i} ({name}): {entry['payload']}"
