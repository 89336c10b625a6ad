"""A sweep's table: its rows kept in memory and rewritten atomically to DIR/results.parquet."""
from __future__ import annotations

import os
import time
from pathlib import Path

from arm_sweep.spec import AXES, N_JOINTS, Axis, Spec

RESULTS = "results.parquet"
WRITE_EVERY_S = 1.0


class Table:
    """The rows of a sweep, kept in memory and rewritten atomically to DIR/results.parquet."""

    def __init__(self, path: Path, spec: Spec, runs: list[dict], existing=None):
        self.path = path
        self.axes = spec.axes
        self.runs = runs
        self.list_axes = {name for name in self.axes
                          if any(isinstance(run[name], list) for run in runs)}
        self.rows: list[dict] = []
        self.existing = existing  # a pyarrow table read for --resume, or None
        self._written = 0.0

    def add(self, rows: list[dict]) -> None:
        for row in rows:
            run = self.runs[row["run_index"]]
            for name in self.axes:
                value = run[name]
                if name in self.list_axes and not isinstance(value, list):
                    value = [float(value)] * N_JOINTS
                row[name] = value
            self.rows.append(row)

    def due(self) -> bool:
        return time.monotonic() - self._written >= WRITE_EVERY_S

    def write(self, final: bool = False) -> None:
        import pyarrow.parquet as pq
        table = self.arrow()
        if final:
            table = table.sort_by("run_index")
        partial = self.path.with_name(self.path.name + ".partial")
        pq.write_table(table, partial)
        os.replace(partial, self.path)
        self._written = time.monotonic()

    def arrow(self):
        import pyarrow as pa
        columns = self.column_order()
        new = pa.Table.from_pylist(self.rows, schema=self.schema(columns)) if self.rows else \
            self.schema(columns).empty_table()
        if self.existing is not None and self.existing.num_rows:
            return pa.concat_tables([self.existing.select(columns).cast(new.schema), new])
        return new

    def column_order(self) -> list[str]:
        first = ["run_index", "run_key"] + self.axes
        sample = self.rows[0] if self.rows else {}
        if not sample and self.existing is not None:
            return self.existing.column_names
        rest = [c for c in sample if c not in first and c != "error"]
        return first + rest + ["error"]

    def schema(self, columns):
        import pyarrow as pa
        types = {"run_index": pa.int64(), "run_key": pa.string(), "steps": pa.int64(),
                 "diverged": pa.bool_(), "error": pa.string()}
        fields = []
        for name in columns:
            if name in types:
                kind = types[name]
            elif name in self.list_axes:
                kind = pa.list_(pa.float64())
            elif name in self.axes:
                kind = _column_type(AXES[name])
            else:
                kind = pa.float64()
            fields.append(pa.field(name, kind))
        return pa.schema(fields)


def _column_type(axis: Axis):
    import pyarrow as pa
    kind = axis.param.kind if axis.parameter else axis.kind
    if kind in ("choice", "str"):
        return pa.string()
    if kind == "bool":
        return pa.bool_()
    if axis.parameter and axis.param.length:  # a wrench
        return pa.list_(pa.float64())
    return pa.float64()


def read_results(out: str | Path):
    """DIR/results.parquet as a pyarrow Table."""
    import pyarrow.parquet as pq
    return pq.read_table(Path(out) / RESULTS)


