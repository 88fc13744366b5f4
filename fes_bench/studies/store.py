"""``DIR/runs.parquet``: one row per finished run, appended as runs finish.

The table is a Parquet dataset folder of part files (``pandas.read_parquet(DIR /
"runs.parquet")`` reads it whole). Each batch of finished rows is written to a hidden
temporary file and renamed into place, so a crash or an interrupt at any moment leaves only
complete parts (readers ignore hidden files, the next open removes them). Readers take the
schema of one part, so every part carries the union of all columns: when new columns appear
(the first successful run of a controller with its own metrics), the older parts are
rewritten with them, each atomically; an interrupted rewrite is completed on the next open.

When a study completes, ``compact`` merges the parts into one (readers open one file instead
of hundreds): the merged part is renamed into place first, marked with the parts it replaces,
and those are deleted after; a crash in between leaves them to the next open to delete.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from fes_bench.studies.execute import ROW_COLUMNS, STATUS_OK

_PART = re.compile(r"^part-(\d{6})\.parquet$")
#: Schema metadata key of a merged part: it holds every row of the parts numbered below it.
_MERGED = b"fes_bench.merged_below"

_FIXED_TYPES = {
    "run_id": pa.string(), "sample": pa.int64(), "controller": pa.string(), "controller_name": pa.string(),
    "status": pa.string(), "error": pa.string(), "seed": pa.int64(), "study_seed": pa.int64(),
    "wall_time_s": pa.float64(), "cpu_time_s": pa.float64(), "worker": pa.string(),
}


class StudyMismatch(ValueError):
    """An output folder that holds runs of another study, or runs without ``--resume``."""


class RunStore:
    """Append-only store of study rows in ``folder/runs.parquet``.

    Args:
        folder: the study's output folder.
        param_types: ``string`` or ``float64`` per parameter name (``param.<name>`` columns).
    """

    def __init__(self, folder: str | Path, param_types: Mapping[str, str] | None = None) -> None:
        self.path = Path(folder) / "runs.parquet"
        self._param_types = {f"param.{k}": pa.string() if v == "string" else pa.float64()
                             for k, v in (param_types or {}).items()}
        self._fields: dict[str, pa.DataType] = {}
        # every part, in order, with its table once read or written (no re-reading at the end)
        self._parts: dict[Path, pa.Table | None] = {}
        self._next = 0
        self._ids: set[str] = set()
        self._failed = 0
        if self.path.is_dir():
            self._open()

    def _open(self) -> None:
        for tmp in self.path.glob(".part-*.tmp"):
            tmp.unlink()  # a write cut short: never renamed into place, so never counted
        parts = sorted(p for p in self.path.iterdir() if _PART.match(p.name))
        schemas = [pq.read_schema(p) for p in parts]
        merged = [i for i, sc in enumerate(schemas) if sc.metadata and _MERGED in sc.metadata]
        if merged:  # a compaction cut short after its rename: its inputs are still there
            last = merged[-1]
            for p in parts[:last]:
                p.unlink()
            parts, schemas = parts[last:], schemas[last:]
        self._parts = {p: pq.read_table(p) for p in parts}
        for s in schemas:
            for f in s:
                self._fields.setdefault(f.name, f.type)
        if any(list(s.names) != list(self._fields) for s in schemas):
            self._rewrite_parts()
        for t in self._parts.values():
            self._ids.update(t.column("run_id").to_pylist())
            self._failed += sum(1 for s in t.column("status").to_pylist() if s != STATUS_OK)
        if parts:
            self._next = int(_PART.match(parts[-1].name).group(1)) + 1

    def run_ids(self) -> set[str]:
        """Ids of the recorded runs."""
        return set(self._ids)

    def failed_count(self) -> int:
        return self._failed

    def _type_of(self, name: str, value: Any) -> pa.DataType:
        if name in _FIXED_TYPES:
            return _FIXED_TYPES[name]
        if name in self._param_types:
            return self._param_types[name]
        return pa.string() if isinstance(value, str) else pa.float64()

    def _schema(self) -> pa.Schema:
        return pa.schema([pa.field(n, t) for n, t in self._fields.items()])

    def append(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write ``rows`` as one new part (and widen older parts if the rows bring new columns)."""
        if not rows:
            return
        self.path.mkdir(parents=True, exist_ok=True)
        grew = False
        for name in ROW_COLUMNS:
            if name not in self._fields:
                self._fields[name] = _FIXED_TYPES[name]
                grew = bool(self._parts)
        for row in rows:
            for name, value in row.items():
                if name not in self._fields:
                    self._fields[name] = self._type_of(name, value)
                    grew = grew or bool(self._parts)
        if grew:
            self._rewrite_parts()
        table = pa.Table.from_pylist([dict(r) for r in rows], schema=self._schema())
        part = self.path / f"part-{self._next:06d}.parquet"
        self._write(table, part)
        self._parts[part] = table
        self._next += 1
        for r in rows:
            self._ids.add(r["run_id"])
            self._failed += r.get("status") != STATUS_OK

    def _table(self) -> pa.Table:
        return pa.concat_tables(list(self._parts.values()))

    def compact(self) -> None:
        """Merge every part into one (crash-safe, see the module docstring)."""
        if len(self._parts) < 2:
            return
        table = self._table().replace_schema_metadata({_MERGED: b"1"})
        part = self.path / f"part-{self._next:06d}.parquet"
        self._write(table, part)
        for p in self._parts:
            p.unlink()
        self._parts = {part: table}
        self._next += 1

    def _write(self, table: pa.Table, part: Path) -> None:
        tmp = part.with_name(f".{part.name}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, part)

    def _rewrite_parts(self) -> None:
        """Give every part the current schema (null columns for the new fields)."""
        schema = self._schema()
        for part, t in self._parts.items():
            if t.schema.equals(schema):
                continue
            cols = [t.column(f.name).cast(f.type) if f.name in t.column_names else pa.nulls(len(t), f.type)
                    for f in schema]
            t = pa.Table.from_arrays(cols, schema=schema)
            self._write(t, part)
            self._parts[part] = t

    def read(self) -> pd.DataFrame:
        """Every recorded row (an empty frame with the fixed columns when there are none)."""
        if not self._parts:
            return pd.DataFrame({c: pd.Series(dtype="object") for c in ROW_COLUMNS})
        return self._table().replace_schema_metadata(None).to_pandas()
