"""Reading saved recordings back with Rerun's own reader (``rr.chunk.RrdReader``)."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import rerun as rr


@dataclass
class Entity:
    """What a file holds for one entity path."""

    rows: int = 0
    static_rows: int = 0
    timelines: set[str] = field(default_factory=set)
    components: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))
    static_components: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))
    index: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))


@dataclass
class Recording:
    """A saved ``.rrd`` file: its store ids and its entities (paths without the leading /)."""

    application_id: str
    recording_id: str
    blueprints: int
    entities: dict[str, Entity]


def read_rrd(path: Path) -> Recording:
    reader = rr.chunk.RrdReader(path)
    stores = reader.recordings()
    assert len(stores) == 1, stores
    entities: dict[str, Entity] = defaultdict(Entity)
    for chunk in reader.stream().to_chunks():
        entity = entities[chunk.entity_path.lstrip("/")]
        batch = chunk.to_record_batch()
        data = {
            f.name: batch.column(i).to_pylist()
            for i, f in enumerate(batch.schema)
            if (f.metadata or {}).get(b"rerun:kind") == b"data"
        }
        if chunk.is_static:
            entity.static_rows += chunk.num_rows
            for name, values in data.items():
                entity.static_components[name] += values
            continue
        entity.rows += chunk.num_rows
        entity.timelines.update(chunk.timeline_names)
        for name, values in data.items():
            entity.components[name] += values
        for timeline in chunk.timeline_names:
            entity.index[timeline] += batch.column(timeline).cast(pa.int64()).to_pylist()
    return Recording(stores[0].application_id, stores[0].recording_id, len(reader.blueprints()),
                     dict(entities))
