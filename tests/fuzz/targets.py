"""Fuzz targets: what every decoder and loader is fed, and the rule they must keep.

The rule: whatever the input, a target raises nothing but the project's own typed errors
(``TelerehabError`` subclasses); anything else escaping is a crash. The property tests of
``tests/fuzz`` run each target for a few hundred examples; ``tools/fuzz.py`` for 100,000 or more.

Inputs are built to get past the first check: besides random bytes, each target gets valid
inputs with a few structured mutations (a field replaced by any value of any type, a key
dropped or added, bytes flipped, inserted or cut), so the later checks are reached too.
"""

from __future__ import annotations

import copy
import dataclasses
import io
import json
import random
import shutil
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import msgpack
import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from telerehab.config.loader import load_toml
from telerehab.config.master import MasterConfig, load_master_config, master_config_from_mapping
from telerehab.config.slave import SlaveConfig, load_slave_config, slave_config_from_mapping
from telerehab.data import Dataset, EpisodeMeta
from telerehab.errors import TelerehabError
from telerehab.learning.model_io import load_gmm
from telerehab.link.codec import decode, decode_command, decode_feedback, encode
from telerehab.link.messages import SCHEMA_VERSION, CommandMsg, FeedbackMsg

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Target:
    """One fuzz target.

    Attributes:
        name: short name, as printed.
        inputs: the hypothesis strategy of its inputs.
        run: feeds one input to the product; ``scratch`` is a folder it may use freely.
            Returns normally or raises a non-project error (the crash to report).
        prepare: makes what ``run`` needs in ``scratch`` once (templates), or None.
        derive: a cheap random variant of an input (more byte or value mutations), which
            ``tools/fuzz.py`` feeds too so that hypothesis's own cost per input is shared by
            several; None where an input costs far more than generating it.
    """

    name: str
    inputs: st.SearchStrategy[Any]
    run: Callable[[Any, Path], None]
    prepare: Callable[[Path], None] | None = None
    derive: Callable[[Any, random.Random], Any] | None = None


def _tolerate(call: Callable[[], Any]) -> Any:
    """Call; a project error is a correct refusal (None), anything else propagates."""
    try:
        return call()
    except TelerehabError:
        return None


# -- byte mutations shared by every target ------------------------------------------------------

def _uniform(low: int, high: int) -> st.SearchStrategy[int]:
    """An int in [low, high], as often uniform as boundary-biased (``st.integers`` favours small
    values: a third of ``integers(0, 10**6)`` are below 1000)."""
    uniform = st.randoms(use_true_random=True).map(lambda r: r.randint(low, high))
    return st.one_of(st.integers(low, high), uniform)


def _one_in(n: int) -> st.SearchStrategy[bool]:
    """True with probability about 1/n."""
    return st.randoms(use_true_random=True).map(lambda r: r.randrange(n) == 0)


Mutation = tuple[str, int, bytes]
"""(kind, position fraction in [0, 1e6], bytes): ``flip``, ``insert``, ``overwrite``, ``cut``."""

_mutations: st.SearchStrategy[list[Mutation]] = st.lists(
    st.tuples(
        st.sampled_from(["flip", "insert", "overwrite", "cut"]),
        _uniform(0, 1_000_000),
        st.binary(min_size=1, max_size=8),
    ),
    min_size=1,
    max_size=4,
)


def mutate(data: bytes, mutations: list[Mutation]) -> bytes:
    """Apply byte mutations; positions are fractions of the length (so they fit any input)."""
    buf = bytearray(data)
    for kind, where, chunk in mutations:
        pos = where * len(buf) // 1_000_001
        if kind == "flip" and buf:
            buf[pos] ^= chunk[0] or 0x01
        elif kind == "insert":
            buf[pos:pos] = chunk
        elif kind == "overwrite":
            buf[pos : pos + len(chunk)] = chunk
        elif kind == "cut":
            del buf[pos : pos + len(chunk) * 16]
    return bytes(buf)


def random_mutations(rng: random.Random) -> list[Mutation]:
    """1-4 mutations drawn from ``rng`` (the same kinds as the strategy's)."""
    return [
        (rng.choice(("flip", "insert", "overwrite", "cut")), rng.randint(0, 1_000_000),
         rng.randbytes(rng.randint(1, 8)))
        for _ in range(rng.randint(1, 4))
    ]


def derive_bytes(data: bytes | bytearray | memoryview, rng: random.Random) -> bytes:
    """A random byte-level variant of an input."""
    return mutate(bytes(data), random_mutations(rng))


# -- the message decoder ------------------------------------------------------------------------

_COMMAND = CommandMsg(SCHEMA_VERSION, "fuzz-session", 7, 7, 0.007, 1_700_000_000_000_000_000,
                      0.1, -0.2, 0.5, 0.25, 1, 99)
_FEEDBACK = FeedbackMsg(SCHEMA_VERSION, "fuzz-session", 7, 7, 0.007, 1_700_000_000_000_000_000,
                        -12.5, 0.1, -0.2, 0.1, 0.5, 0.25, 1, 99)
_WIRE_KEYS = sorted({*msgpack.unpackb(encode(_COMMAND)), *msgpack.unpackb(encode(_FEEDBACK))})

_msgpack_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**64 - 1),
    st.integers(-3, 3),
    st.floats(width=64),
    st.floats(width=32),
    st.text(max_size=70),
    st.binary(max_size=16),
    st.builds(msgpack.ExtType, st.integers(0, 127), st.binary(max_size=4)),
)
_msgpack_values = st.recursive(
    _msgpack_scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(st.text(max_size=4), st.integers(-2, 2)), inner, max_size=4),
    ),
    max_leaves=8,
)


@st.composite
def _wire_maps(draw: st.DrawFn) -> bytes:
    """A valid message's map with fields replaced, dropped or added, then packed."""
    base = msgpack.unpackb(encode(draw(st.sampled_from([_COMMAND, _FEEDBACK]))))
    for key in draw(st.lists(st.sampled_from(sorted(base)), max_size=3)):
        base[key] = draw(_msgpack_values)
    for key in draw(st.lists(st.sampled_from(sorted(base)), max_size=2)):
        base.pop(key, None)
    for key in draw(st.lists(st.one_of(st.sampled_from(_WIRE_KEYS), st.text(max_size=5),
                                       st.integers(-2, 2)), max_size=2)):
        base[key] = draw(_msgpack_values)
    packed: bytes = msgpack.packb(base, use_bin_type=draw(st.booleans()))
    return packed


codec_inputs: st.SearchStrategy[bytes | bytearray | memoryview] = st.one_of(
    st.binary(max_size=400),
    _wire_maps(),
    st.builds(mutate, st.sampled_from([encode(_COMMAND), encode(_FEEDBACK)]), _mutations),
    st.builds(mutate, _wire_maps(), _mutations),
    st.builds(lambda v: msgpack.packb(v, use_bin_type=True), _msgpack_values),
    st.binary(min_size=4097, max_size=5000),
).flatmap(lambda data: st.sampled_from([data, bytearray(data), memoryview(data)]))


def run_codec(data: bytes | bytearray | memoryview, scratch: Path) -> None:
    """Every decoder on ``data``; a message one accepts must survive an encode/decode trip."""
    for decoder in (decode, decode_command, decode_feedback):
        msg = _tolerate(lambda decoder=decoder: decoder(data))  # type: ignore[misc]
        if msg is not None:
            again = decoder(encode(msg))
            if again != msg:
                raise AssertionError(f"round trip changed {msg!r} into {again!r}")


# -- the config loaders -------------------------------------------------------------------------

_huge_ints = st.one_of(
    st.sampled_from([10**400, -(10**400), 2**1024, 2**63, -(2**63) - 1, 2**64]),
    st.just(5000).map(lambda digits: 10**digits),  # built lazily: its repr would raise
)
"""Integers a TOML parser accepts (tomllib has no size limit) but no float holds; the last one
has more digits than Python converts to or from text by default (4300)."""
_toml_scalars = st.one_of(
    st.booleans(),
    st.integers(),
    st.integers(-5, 5),
    _huge_ints,
    st.floats(),
    st.text(max_size=12),
    st.sampled_from(["", "tls/127.0.0.1:7447", "tcp/127.0.0.1:7447", "peer", "client",
                     "realtime", "lockstep", "replay", "therapist", "tmkt", "/nonexistent"]),
    st.datetimes(),
    st.dates(),
    st.times(),
)
_toml_values = st.recursive(
    _toml_scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=6), inner, max_size=3),
    ),
    max_leaves=6,
)


def _value_for(hint: Any) -> st.SearchStrategy[Any]:
    """A value of the hinted type (often of the right shape, sometimes not), or any value."""
    origin = get_origin(hint)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        right: st.SearchStrategy[Any] = _mapping_for(hint)
    elif origin is Literal:
        right = st.sampled_from(get_args(hint))
    elif origin in (typing.Union, types.UnionType):
        right = st.one_of([_value_for(a) for a in get_args(hint) if a is not type(None)])
    elif origin is tuple:
        args = get_args(hint)
        element = _value_for(args[0])
        size = (0, 8) if len(args) == 2 and args[1] is Ellipsis else (len(args), len(args))
        right = st.lists(element, min_size=max(0, size[0] - 1), max_size=size[1] + 1)
    elif hint is float:
        right = st.one_of(st.floats(), st.integers(), st.floats(-10.0, 10.0), _huge_ints)
    elif hint is int:
        right = st.one_of(st.integers(), st.integers(-3, 10), _huge_ints)
    elif hint is bool:
        right = st.booleans()
    elif hint is str:
        right = st.one_of(st.text(max_size=12), _toml_scalars)
    else:
        right = _toml_values
    return st.one_of(right, right, right, _toml_values)


def _mapping_for(cls: type) -> st.SearchStrategy[dict[str, Any]]:
    """A TOML-ish table for a config dataclass: some of its fields, now and then a stray key."""
    hints = get_type_hints(cls)
    fields = {f.name: st.deferred(lambda h=hints[f.name]: _value_for(h))
              for f in dataclasses.fields(cls)}
    known = st.fixed_dictionaries({}, optional=fields)  # type: ignore[arg-type]
    stray = st.dictionaries(st.text(max_size=8), _toml_values, max_size=1)
    return st.builds(lambda a, b, extra: {**a, **(b if extra else {})}, known, stray,
                     _one_in(10))


_NASTY: tuple[Any, ...] = (10**400, -(10**400), 2**63, -1, 0, 1e-320, float("nan"),
                           float("inf"), -float("inf"), True, "", "x" * 300, [], {}, [1.0, 2.0],
                           {"a": {"b": 1}}, "tls/127.0.0.1:1", "tcp/127.0.0.1:1", None)
"""Values a mapping's leaf is set to by :func:`derive_config` (None: the key is removed)."""


def derive_config(case: tuple[str, Any], rng: random.Random) -> tuple[str, Any]:
    """A random variant: bytes mutated, or one entry of a mapping replaced, removed or added."""
    kind, data = case
    if kind == "file":
        return kind, derive_bytes(data, rng)
    data = copy.deepcopy(data)
    node = data
    while True:
        keys = sorted(node)
        if not keys or rng.random() < 0.3:
            node[rng.choice(("seed", "x", "enabled", "mode", ""))] = rng.choice(_NASTY[:-1])
            return kind, data
        key = rng.choice(keys)
        if isinstance(node[key], dict) and rng.random() < 0.7:
            node = node[key]
            continue
        value = rng.choice(_NASTY)
        if value is None:
            del node[key]
        else:
            node[key] = value
        return kind, data


def _toml_text(name: str) -> str:
    return (REPO / "configs" / name).read_text()


@st.composite
def _edited_toml(draw: st.DrawFn) -> bytes:
    """A real config file with lines dropped, duplicated or given another value."""
    lines = _toml_text(draw(st.sampled_from(["slave.toml", "master.toml", "secure/slave.toml",
                                             "secure/master.toml"]))).splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(_uniform(0, len(lines) - 1))
        action = draw(st.sampled_from(["drop", "dup", "value", "raw"]))
        if action == "drop":
            del lines[i]
        elif action == "dup":
            lines.insert(i, lines[i])
        elif action == "value" and "=" in lines[i]:
            key = lines[i].split("=", 1)[0]
            literal = draw(st.sampled_from(["1e999", "-0", "nan", "inf", "1" + "0" * 400,
                                            '"x"', "[]", "{}", "true", "1979-05-27", "[1, 2, 3]",
                                            "-1", "0", "1e-320", '"tls/h:1"', "{a = 1}",
                                            "9" * 5000]))
            lines[i] = f"{key}= {literal}"
        else:
            lines[i] = draw(st.text(max_size=20))
    return "\n".join(lines).encode()


config_inputs: st.SearchStrategy[tuple[str, Any]] = st.one_of(
    st.tuples(st.just("slave-mapping"), _mapping_for(SlaveConfig)),
    st.tuples(st.just("master-mapping"), _mapping_for(MasterConfig)),
    st.tuples(st.just("any-mapping"), st.dictionaries(st.text(max_size=10), _toml_values,
                                                      max_size=4)),
    st.tuples(st.just("file"), st.binary(max_size=300)),
    st.tuples(st.just("file"), _edited_toml()),
    st.tuples(st.just("file"), st.builds(
        mutate, st.sampled_from([_toml_text("slave.toml").encode(),
                                 _toml_text("master.toml").encode()]), _mutations)),
)


def run_config(case: tuple[str, Any], scratch: Path) -> None:
    """Both sides' loaders on a mapping, or on bytes written as a TOML file."""
    kind, data = case
    if kind == "file":
        path = scratch / "fuzz.toml"
        path.write_bytes(data)
        _tolerate(lambda: load_toml(path))
        _tolerate(lambda: load_slave_config(path))
        _tolerate(lambda: load_master_config(path))
        return
    _tolerate(lambda: slave_config_from_mapping(data, "fuzz.toml", scratch))
    _tolerate(lambda: master_config_from_mapping(data, "fuzz.toml", scratch))


# -- the model loader ---------------------------------------------------------------------------

_VALID_ARRAYS: dict[str, np.ndarray] = {
    "format": np.array("telerehab.gmm"),
    "format_version": np.array(1, dtype=np.int64),
    "priors": np.array([0.4, 0.6]),
    "means": np.array([[0.0, 0.1], [0.2, -0.1]]),
    "covariances": np.array([[[0.01, 0.002], [0.002, 0.04]], [[0.02, 0.0], [0.0, 0.01]]]),
    "dim_names": np.array(["position", "velocity"]),
    "units": np.array(["m", "m/s"]),
    "metadata": np.array(['{"seed": 3}']),
}
_dtypes = st.sampled_from(["<f8", ">f8", "<f4", "<f2", "<i8", "<u8", "|u1", "|b1", "<c16",
                           "<U8", "|S4", "<M8[s]"])
_arrays = st.one_of(
    hnp.arrays(_dtypes, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3)),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3, min_side=1, max_side=3),
               elements=st.floats(width=64)),
    st.sampled_from([np.array("telerehab.gmm"), np.array(["{}"]), np.array(['[1]']),
                     np.array(["{"]), np.array(2**62, dtype=np.int64),
                     np.array(-1, dtype=np.int64), np.array([0.5, 0.5]),
                     np.array([[1e300, -1e300]]), np.zeros((2, 2, 2)),
                     np.array([[[1e-300, 1e300], [1e300, 1e-300]]]),
                     np.array([[[1.0, 1.0], [1.0, 1.0]]])]),
)


@st.composite
def _model_arrays(draw: st.DrawFn) -> bytes:
    """A model's arrays with some replaced, dropped or added, saved as an .npz."""
    arrays = dict(_VALID_ARRAYS)
    for key in draw(st.lists(st.sampled_from(sorted(arrays)), max_size=3)):
        arrays[key] = draw(_arrays)
    if draw(_one_in(6)):
        arrays.pop(draw(st.sampled_from(sorted(arrays))))
    if draw(_one_in(10)):
        arrays[draw(st.text("abcxyz_", min_size=1, max_size=5))] = draw(_arrays)
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **arrays)
    return buf.getvalue()


def _template_bytes() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **_VALID_ARRAYS)
    return buf.getvalue()


model_inputs: st.SearchStrategy[bytes] = st.one_of(
    st.binary(max_size=600),
    _model_arrays(),
    st.builds(mutate, st.just(_template_bytes()), _mutations),
    st.builds(mutate, _model_arrays(), _mutations),
)


def run_model(data: bytes, scratch: Path) -> None:
    """``load_gmm`` on ``data`` written as a model file."""
    path = scratch / "fuzz-model.npz"
    path.write_bytes(data)
    _tolerate(lambda: load_gmm(path))


# -- the dataset reader -------------------------------------------------------------------------

DATASET_TEMPLATE = "template-dataset"
_COLUMNS = ("tick", "time_s", "x_m", "force_n")


def _meta(trial: int) -> EpisodeMeta:
    return EpisodeMeta(participant=1, modality="tmkt", trial=trial, control_period_s=1e-3,
                       seed=5, link_profile={"delay_s": 0.0}, config={"seed": 5})


def prepare_dataset(scratch: Path) -> None:
    """A dataset with a complete episode, an aborted one and one left ``recording``."""
    staging = scratch / "staging-dataset"
    dataset = Dataset.create(staging)
    with dataset.begin_episode(_meta(1), _COLUMNS) as recorder:
        for k in range(30):
            recorder.append_row([k, k * 1e-3, 0.01 * k, -1.5])
    aborted = dataset.begin_episode(_meta(2), _COLUMNS)
    aborted.append_row([0, 0.0, 0.0, 0.0])
    aborted.abort("fuzz template")
    live = dataset.begin_episode(_meta(3), _COLUMNS, flush_interval_s=0.002)
    for k in range(12):
        live.append_row([k, k * 1e-3, 0.01 * k, 2.0])
    live.flush()
    # Copied while its recorder holds the lock: in the copy, it is a dead recorder's episode.
    shutil.copytree(staging, scratch / DATASET_TEMPLATE)
    live.abort("fuzz template done")
    shutil.rmtree(staging)


def template_files(scratch: Path) -> list[str]:
    root = scratch / DATASET_TEMPLATE
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


_json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-2, 40),
              st.floats(allow_nan=False), st.text(max_size=8),
              st.sampled_from(["complete", "recovered", "recording", "incomplete", "signals.npz",
                               "time_s", "000001", "0" * 64])),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=5,
)

DatasetEdit = tuple[str, int, Any]
"""(kind, which file (index into the template's files, modulo), argument)."""

_dataset_edits: st.SearchStrategy[list[DatasetEdit]] = st.lists(
    st.one_of(
        st.tuples(st.just("bytes"), _uniform(0, 99), _mutations),
        st.tuples(st.just("json"), _uniform(0, 99),
                  st.tuples(st.lists(_uniform(0, 30), min_size=1, max_size=3), _json_values)),
        st.tuples(st.just("replace"), _uniform(0, 99), st.binary(max_size=64)),
        st.tuples(st.sampled_from(["delete", "to-folder", "empty"]), _uniform(0, 99),
                  st.none()),
        st.tuples(st.just("stray"), _uniform(0, 99),
                  st.sampled_from(["episodes/junk", "episodes/000009", "episodes/0000x1",
                                   "episodes/.000004.staging", "episodes/000001/.x.tmp"])),
    ),
    min_size=1,
    max_size=3,
)


def _edit_json(text: bytes, where: list[int], value: Any) -> bytes:
    """Replace (or add) the value at a path of list indices / sorted-key positions."""
    try:
        doc = json.loads(text)
    except ValueError:
        return text
    if not isinstance(doc, dict | list):
        return json.dumps(value).encode()
    node: Any = doc
    for depth, index in enumerate(where):
        keys: list[Any] = sorted(node) if isinstance(node, dict) else list(range(len(node)))
        if not keys:
            break
        key = keys[index % len(keys)]
        if depth == len(where) - 1 or not isinstance(node[key], dict | list):
            node[key] = value
            break
        node = node[key]
    return json.dumps(doc, allow_nan=True).encode()


def run_dataset(edits: list[DatasetEdit], scratch: Path) -> None:
    """Corrupt a copy of the template, then open, check and load it, read-only then recovering."""
    root = scratch / "fuzz-dataset"
    if root.exists():
        shutil.rmtree(root)
    shutil.copytree(scratch / DATASET_TEMPLATE, root)
    files = template_files(scratch)
    for kind, which, arg in edits:
        path = root / files[which % len(files)]
        if kind == "stray":
            target = root / arg
            target.parent.mkdir(parents=True, exist_ok=True)
            if not target.exists():
                target.mkdir() if "." not in target.name[1:] else target.write_bytes(b"x")
            continue
        if not path.is_file():
            continue
        if kind == "bytes":
            path.write_bytes(mutate(path.read_bytes(), arg))
        elif kind == "json":
            path.write_bytes(_edit_json(path.read_bytes(), *arg))
        elif kind == "replace":
            path.write_bytes(arg)
        elif kind == "empty":
            path.write_bytes(b"")
        elif kind == "delete":
            path.unlink()
        elif kind == "to-folder":
            path.unlink()
            path.mkdir()
    for recover in (False, True):
        dataset = _tolerate(lambda recover=recover: Dataset.open(root, recover=recover))
        if dataset is None:
            continue
        _tolerate(dataset.check)
        for episode_id in dataset.episode_ids():
            episode = _tolerate(lambda d=dataset, e=episode_id: d.load(e))
            if episode is not None:
                table = episode.table()
                if not np.all(np.diff(episode.time_s) > 0) or table.shape[0] != episode.rows:
                    raise AssertionError(f"episode {episode_id} loaded with bad time or rows")


dataset_inputs = _dataset_edits

TARGETS: tuple[Target, ...] = (
    Target("codec", codec_inputs, run_codec, derive=derive_bytes),
    Target("config", config_inputs, run_config, derive=derive_config),
    Target("model", model_inputs, run_model, derive=derive_bytes),
    Target("dataset", dataset_inputs, run_dataset, prepare_dataset),
)
"""The four targets, in the order tools/fuzz.py runs them."""

