"""Episode metadata: what a recorder is told (EpisodeMeta), what meta.json holds (EpisodeInfo)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, get_args

from telerehab import __version__
from telerehab.errors import DatasetError

Modality = Literal["rmkt", "tmkt"]
"""Robot-mediated (``rmkt``: the therapist moves the robot by hand) or telerobot-mediated
(``tmkt``: through the haptic master) kinesthetic teaching."""
EpisodeStatus = Literal["recording", "complete", "incomplete", "recovered"]
"""``recording``: a recorder is (or was, until recovery) writing it; ``complete``: finished;
``recovered``: its recorder died and the rows on disk were kept; ``incomplete``: aborted or
nothing usable survived (no data to load)."""

MODALITIES: Final[tuple[Modality, ...]] = get_args(Modality)
STATUSES: Final[tuple[EpisodeStatus, ...]] = get_args(EpisodeStatus)
LOADABLE: Final[tuple[EpisodeStatus, ...]] = ("complete", "recovered")
"""Statuses whose episode has a verified ``signals.npz``."""

META_FORMAT: Final = "telerehab.episode"
META_FORMAT_VERSION: Final = 1

_COLUMN_RE: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_EPISODE_ID_RE: Final = re.compile(r"[0-9]{6,}\Z")
_SHA256_RE: Final = re.compile(r"[0-9a-f]{64}\Z")
_UNIT_SUFFIXES: Final = (
    ("_m_s2", "m/s^2"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_rad", "rad"),
    ("_deg", "deg"),
    ("_pct", "%"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_mm", "mm"),
    ("_nm", "N*m"),
    ("_ns", "ns"),
    ("_m", "m"),
    ("_n", "N"),
    ("_s", "s"),
)


def unit_of(column: str) -> str:
    """The unit a column's name declares by its suffix (style.md §2), ``"1"`` if none.

    ``"sd_m_s"`` → ``"m/s"``, ``"force_n"`` → ``"N"``, ``"time_s"`` → ``"s"``,
    ``"hold"`` → ``"1"`` (counts, flags and ticks are dimensionless).
    """
    for suffix, unit in _UNIT_SUFFIXES:
        if column.endswith(suffix) and len(column) > len(suffix):
            return unit
    return "1"


def is_episode_id(name: str) -> bool:
    """Whether ``name`` is an episode folder name (six or more decimal digits)."""
    return _EPISODE_ID_RE.match(name) is not None


def _json_object(value: Mapping[str, Any], what: str) -> dict[str, Any]:
    """``value`` as a plain JSON object (tuples become lists), or DatasetError."""
    try:
        text = json.dumps(dict(value), allow_nan=False, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"EpisodeMeta: {what} is not strict-JSON-serialisable: {exc}") from exc
    result: dict[str, Any] = json.loads(text)
    return result


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class EpisodeMeta:
    """What the caller knows about a trial before recording it.

    Attributes:
        participant: participant number (>= 0).
        modality: ``"rmkt"`` or ``"tmkt"``.
        trial: trial number (>= 0).
        control_period_s: control period in [s] (the row period), > 0.
        seed: the session's RNG seed.
        link_profile: the link's delay/jitter/loss profile (a JSON object, e.g.
            ``dataclasses.asdict(cfg.link)``).
        config: the full configuration of the run (a JSON object).
        software_version: the recording software's version.

    Raises:
        DatasetError: a field is out of range or not JSON-serialisable.
    """

    participant: int
    modality: Modality
    trial: int
    control_period_s: float
    seed: int
    link_profile: Mapping[str, Any]
    config: Mapping[str, Any]
    software_version: str = __version__

    def __post_init__(self) -> None:
        for name in ("participant", "trial"):
            value = getattr(self, name)
            if not _is_int(value) or value < 0:
                raise DatasetError(f"EpisodeMeta: {name} = {value!r}; expected an integer >= 0")
        if not _is_int(self.seed):
            raise DatasetError(f"EpisodeMeta: seed = {self.seed!r}; expected an integer")
        if self.modality not in MODALITIES:
            raise DatasetError(
                f"EpisodeMeta: modality = {self.modality!r}; available: {', '.join(MODALITIES)}"
            )
        period = self.control_period_s
        if not isinstance(period, int | float) or not math.isfinite(period) or period <= 0:
            raise DatasetError(
                f"EpisodeMeta: control_period_s = {period!r}; expected a finite number > 0"
            )
        if not isinstance(self.software_version, str) or not self.software_version:
            raise DatasetError(
                f"EpisodeMeta: software_version = {self.software_version!r}; expected a string"
            )
        object.__setattr__(self, "control_period_s", float(period))
        object.__setattr__(self, "link_profile", _json_object(self.link_profile, "link_profile"))
        object.__setattr__(self, "config", _json_object(self.config, "config"))


def validate_columns(
    columns: tuple[str, ...], units: tuple[str, ...] | None, time_column: str
) -> tuple[str, ...]:
    """Check column names and return their units (from the names if ``units`` is None).

    Raises:
        DatasetError: no columns, a duplicate or invalid name, a units tuple of the wrong length,
            or ``time_column`` missing.
    """
    if not columns:
        raise DatasetError("an episode needs at least one column")
    for name in columns:
        if not isinstance(name, str) or not _COLUMN_RE.match(name):
            raise DatasetError(
                f"column name {name!r} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)"
            )
    if len(set(columns)) != len(columns):
        dupes = sorted({c for c in columns if columns.count(c) > 1})
        raise DatasetError(f"duplicate column names: {', '.join(dupes)}")
    if time_column not in columns:
        raise DatasetError(
            f"time column {time_column!r} is not among the columns: {', '.join(columns)}"
        )
    if units is None:
        return tuple(unit_of(c) for c in columns)
    if len(units) != len(columns) or not all(isinstance(u, str) and u for u in units):
        raise DatasetError(
            f"units must be {len(columns)} non-empty strings (one per column), got {units!r}"
        )
    return tuple(units)


@dataclass(frozen=True)
class EpisodeInfo:
    """The content of an episode's ``meta.json``: metadata, layout and state.

    Attributes:
        episode_id: the folder name, six or more digits.
        status: see :data:`EpisodeStatus`.
        meta: what the caller gave the recorder.
        columns: column names in storage order, units in the names.
        units: unit of each column (``"1"``: dimensionless).
        time_column: the column holding sim time [s], finite and strictly increasing.
        rows: rows stored (``signals.npz``) or, while recording, rows begun with (0).
        start_wall_time_s: wall-clock time the episode began [s since the Unix epoch].
        end_wall_time_s: wall-clock time it was finished, aborted or recovered, else None.
        first_time_s: the time column's first value, None without rows.
        last_time_s: the time column's last value, None without rows.
        data_bytes: size of ``signals.npz`` [bytes] when loadable, else None.
        sha256: SHA-256 (hex) of ``signals.npz`` when loadable, else None.
        reason: why it is incomplete or recovered (empty otherwise).
    """

    episode_id: str
    status: EpisodeStatus
    meta: EpisodeMeta
    columns: tuple[str, ...]
    units: tuple[str, ...]
    time_column: str
    rows: int
    start_wall_time_s: float
    end_wall_time_s: float | None = None
    first_time_s: float | None = None
    last_time_s: float | None = None
    data_bytes: int | None = None
    sha256: str | None = None
    reason: str = ""

    @property
    def duration_s(self) -> float:
        """Sim time from the first to the last row [s] (0 with fewer than two rows)."""
        if self.first_time_s is None or self.last_time_s is None:
            return 0.0
        return self.last_time_s - self.first_time_s

    def replace(self, **changes: Any) -> EpisodeInfo:
        """A copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)


def info_to_json(info: EpisodeInfo) -> dict[str, Any]:
    """The ``meta.json`` object of ``info``."""
    m = info.meta
    return {
        "format": META_FORMAT,
        "format_version": META_FORMAT_VERSION,
        "episode_id": info.episode_id,
        "status": info.status,
        "reason": info.reason,
        "participant": m.participant,
        "modality": m.modality,
        "trial": m.trial,
        "seed": m.seed,
        "link_profile": dict(m.link_profile),
        "config": dict(m.config),
        "software_version": m.software_version,
        "control_period_s": m.control_period_s,
        "columns": [{"name": c, "unit": u} for c, u in zip(info.columns, info.units, strict=True)],
        "time_column": info.time_column,
        "rows": info.rows,
        "start_wall_time_s": info.start_wall_time_s,
        "end_wall_time_s": info.end_wall_time_s,
        "first_time_s": info.first_time_s,
        "last_time_s": info.last_time_s,
        "data_file": "signals.npz" if info.status in LOADABLE else None,
        "data_bytes": info.data_bytes,
        "sha256": info.sha256,
    }


class _Fields:
    """Typed access to a JSON object's fields with errors naming the file and the field."""

    def __init__(self, obj: dict[str, Any], source: Path) -> None:
        self.obj = obj
        self.source = source

    def fail(self, key: str, expected: str) -> DatasetError:
        value = self.obj.get(key, "<missing>")
        shown = value if not isinstance(value, dict | list) else type(value).__name__
        return DatasetError(f"{self.source}: field {key!r} = {shown!r}; expected {expected}")

    def get(self, key: str) -> Any:
        if key not in self.obj:
            raise DatasetError(f"{self.source}: missing field {key!r}")
        return self.obj[key]

    def str_(self, key: str, *, empty: bool = False) -> str:
        v = self.get(key)
        if not isinstance(v, str) or (not empty and not v):
            raise self.fail(key, "a string" if empty else "a non-empty string")
        return v

    def int_(self, key: str, minimum: int | None = None) -> int:
        v = self.get(key)
        if not _is_int(v) or (minimum is not None and v < minimum):
            raise self.fail(key, "an integer" + (f" >= {minimum}" if minimum is not None else ""))
        result: int = v
        return result

    def float_(self, key: str) -> float:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, "a finite number")
        return float(v)

    def opt_float(self, key: str) -> float | None:
        return None if self.get(key) is None else self.float_(key)

    def opt_int(self, key: str, minimum: int) -> int | None:
        return None if self.get(key) is None else self.int_(key, minimum)

    def object_(self, key: str) -> dict[str, Any]:
        v = self.get(key)
        if not isinstance(v, dict):
            raise self.fail(key, "a JSON object")
        result: dict[str, Any] = v
        return result


def info_from_json(obj: Any, source: Path) -> EpisodeInfo:
    """Validate a parsed ``meta.json`` and build its :class:`EpisodeInfo`.

    Args:
        obj: the parsed JSON value.
        source: the file it came from (named in every error).

    Raises:
        DatasetError: wrong format or version, a missing field, a wrong type or value.
    """
    if not isinstance(obj, dict):
        raise DatasetError(f"{source}: expected a JSON object, got {type(obj).__name__}")
    f = _Fields(obj, source)
    if f.get("format") != META_FORMAT:
        raise f.fail("format", repr(META_FORMAT))
    if f.get("format_version") != META_FORMAT_VERSION:
        raise f.fail("format_version", f"{META_FORMAT_VERSION} (the only version supported)")
    episode_id = f.str_("episode_id")
    if not is_episode_id(episode_id):
        raise f.fail("episode_id", "six or more digits")
    status = f.get("status")
    if status not in STATUSES:
        raise f.fail("status", f"one of {', '.join(STATUSES)}")
    modality = f.get("modality")
    if modality not in MODALITIES:
        raise f.fail("modality", f"one of {', '.join(MODALITIES)}")
    raw_columns = f.get("columns")
    if not isinstance(raw_columns, list) or not all(
        isinstance(c, dict) and isinstance(c.get("name"), str) and isinstance(c.get("unit"), str)
        for c in raw_columns
    ):
        raise f.fail("columns", 'a list of {"name": str, "unit": str}')
    columns = tuple(str(c["name"]) for c in raw_columns)
    units = tuple(str(c["unit"]) for c in raw_columns)
    time_column = f.str_("time_column")
    try:
        validate_columns(columns, units, time_column)
        meta = EpisodeMeta(
            participant=f.int_("participant", 0),
            modality=modality,
            trial=f.int_("trial", 0),
            control_period_s=f.float_("control_period_s"),
            seed=f.int_("seed"),
            link_profile=f.object_("link_profile"),
            config=f.object_("config"),
            software_version=f.str_("software_version"),
        )
    except DatasetError as exc:
        if str(exc).startswith(str(source)):
            raise
        raise DatasetError(f"{source}: {exc}") from None
    sha = f.get("sha256")
    if sha is not None and (not isinstance(sha, str) or not _SHA256_RE.match(sha)):
        raise f.fail("sha256", "64 lowercase hex digits or null")
    info = EpisodeInfo(
        episode_id=episode_id,
        status=status,
        meta=meta,
        columns=columns,
        units=units,
        time_column=time_column,
        rows=f.int_("rows", 0),
        start_wall_time_s=f.float_("start_wall_time_s"),
        end_wall_time_s=f.opt_float("end_wall_time_s"),
        first_time_s=f.opt_float("first_time_s"),
        last_time_s=f.opt_float("last_time_s"),
        data_bytes=f.opt_int("data_bytes", 0),
        sha256=sha,
        reason=f.str_("reason", empty=True),
    )
    if info.status in LOADABLE:
        if info.sha256 is None or info.data_bytes is None:
            raise DatasetError(
                f"{source}: status {info.status!r} needs sha256 and data_bytes, got null"
            )
        if info.rows < 1:
            raise f.fail("rows", f"an integer >= 1 for a {info.status} episode")
    return info
