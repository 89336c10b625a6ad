"""Helpers of the sweep tests: specs written to files, rows compared bit for bit."""
import json
import math
import struct
import time
from pathlib import Path

import yaml


def write_spec(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def wait_for_first_rows(process, out: Path, deadline: float) -> None:
    """Until the sweep ``process`` has written its first rows to ``out`` (or time.monotonic()
    passes ``deadline``), asserting that it is still running."""
    while not (Path(out) / "results.parquet").exists() and time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.02)


def exact(value):
    """A value with every float as its 64 bits, so NaN compares and -0.0 differs from 0.0."""
    if isinstance(value, float):
        return struct.pack("<d", value).hex()
    if isinstance(value, list):
        return [exact(v) for v in value]
    return value


def rows_of(out: Path, drop=("wall_s",)) -> dict:
    """{run_index: row as JSON text of exact values}, without the wall time (not a result)."""
    import pyarrow.parquet as pq
    rows = pq.read_table(Path(out) / "results.parquet").to_pylist()
    indices = [row["run_index"] for row in rows]
    assert len(indices) == len(set(indices)), "a run appears twice"
    return {row["run_index"]: json.dumps({k: exact(v) for k, v in row.items() if k not in drop},
                                         sort_keys=True) for row in rows}


def finite(x) -> bool:
    return isinstance(x, float) and math.isfinite(x)
