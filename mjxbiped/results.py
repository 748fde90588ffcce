"""What runs write, defined once for train.py, eval.py and the report: JSON and CSV files,
per-instance metric records, tables over a mass × length grid (host side, no JAX)."""

from __future__ import annotations

import csv
import gzip
import json
import pathlib
from typing import Callable, Sequence

import numpy as np

from mjxbiped import sweep


def json_default(v):
  """numpy scalars and arrays as JSON numbers and lists; anything else is refused."""
  if isinstance(v, np.generic):
    return v.item()
  if isinstance(v, np.ndarray):
    return v.tolist()
  raise TypeError(f"not JSON serialisable: {type(v)}")


def write_json(path, obj):
  pathlib.Path(path).write_text(json.dumps(obj, indent=1, default=json_default))


def open_csv(path):
  """A run's CSV file for reading as text: `path`, or `path`.gz where it was kept compressed
  (the committed records in results/)."""
  path = pathlib.Path(path)
  if not path.exists() and path.with_name(path.name + ".gz").exists():
    return gzip.open(path.with_name(path.name + ".gz"), "rt", newline="")
  return open(path, newline="")


def write_csv(path, records: Sequence[dict], fields: Sequence[str] | None = None):
  """One row per record; the columns are `fields` (default: every record's keys, in order of
  first appearance; a record without one leaves its cell empty)."""
  if fields is None:
    fields = list(dict.fromkeys(k for r in records for k in r))
  with open(path, "w", newline="") as f:
    w = csv.DictWriter(f, fields)
    w.writeheader()
    w.writerows(records)


def metric_record(metrics: dict, k: int) -> dict:
  """Instance k of `rollout.summarize`'s walking metrics as plain numbers."""
  return {key: (bool(v[k]) if v.dtype == bool else int(v[k]) if key == "steps" else str(v[k]) if v.dtype.kind in "US"
                else float(v[k])) for key, v in metrics.items()}


def on_grid(records: Sequence[dict], grid: dict[str, list[float]], reduce: Callable[[list], dict]) -> list[dict]:
  """Per cell of `grid` (name → values, e.g. mass_scale and length_scale; cells in
  `sweep.product`'s order): the cell's values and `reduce(the records in it)`."""
  rows = []
  for cell in sweep.product(grid):
    rs = [r for r in records if all(abs(r[n] - v) < 1e-9 for n, v in cell.items())]
    rows.append(dict(**cell, **reduce(rs)))
  return rows
