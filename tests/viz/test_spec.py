"""The ``--rerun`` spec: every valid spelling, and errors that name the spec and the choices."""

from __future__ import annotations

from pathlib import Path

import pytest

from telerehab.errors import ConfigError
from telerehab.viz import SPEC_CHOICES, SinkSpec, parse_sink_spec
from telerehab.viz.spec import DEFAULT_CONNECT_URL, DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("off", SinkSpec("off")),
        ("spawn", SinkSpec("spawn")),
        ("connect", SinkSpec("connect", url=DEFAULT_CONNECT_URL)),
        ("connect=rerun+http://10.0.0.2:9876/proxy",
         SinkSpec("connect", url="rerun+http://10.0.0.2:9876/proxy")),
        ("serve", SinkSpec("serve", grpc_port=DEFAULT_GRPC_PORT, web_port=DEFAULT_WEB_PORT)),
        ("serve=9000", SinkSpec("serve", grpc_port=9000, web_port=DEFAULT_WEB_PORT)),
        ("serve=9000,9001", SinkSpec("serve", grpc_port=9000, web_port=9001)),
        ("save=runs/a.rrd", SinkSpec("save", path=Path("runs/a.rrd"))),
        (" save=x.rrd ", SinkSpec("save", path=Path("x.rrd"))),
    ],
)
def test_valid_specs_parse_and_spell_back(text: str, expected: SinkSpec) -> None:
    spec = parse_sink_spec(text)
    assert spec == expected
    assert parse_sink_spec(spec.to_text()) == spec
    assert spec.enabled == (spec.mode != "off")


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "unknown mode"),
        ("rerun", "unknown mode"),
        ("Save=x.rrd", "unknown mode"),
        ("off=1", "takes no value"),
        ("spawn=x", "takes no value"),
        ("save", "needs a path"),
        ("save=", "needs a path"),
        ("connect=http://host:9876/proxy", "rerun+http://HOST:PORT/proxy"),
        ("connect=rerun+http://host:9876", "rerun+http://HOST:PORT/proxy"),
        ("serve=0", "port '0'"),
        ("serve=70000", "port '70000'"),
        ("serve=abc", "port 'abc'"),
        ("serve=9000,9000", "must differ"),
        ("serve=1,2,3", "at most two"),
    ],
)
def test_bad_specs_raise_config_error_naming_spec_and_choices(text: str, why: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_sink_spec(text)
    message = str(info.value)
    assert repr(text) in message
    assert why in message
    assert SPEC_CHOICES in message
    assert isinstance(info.value, ValueError)


def test_role_placeholder_in_a_save_path() -> None:
    spec = parse_sink_spec("save=runs/s1/{role}.rrd")
    assert spec.for_role("slave").path == Path("runs/s1/slave.rrd")
    assert spec.for_role("master").path == Path("runs/s1/master.rrd")
    plain = parse_sink_spec("save=runs/s1/one.rrd")
    assert plain.for_role("slave") is plain
