"""A robustness batch finishes whatever its variants do: one that falls at once (the plotted
one included) still gets its metrics, and a plot with nothing to draw is a note, not a crash."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import eval as eval_cli
from mjxbiped import controller as ctl
from mjxbiped import plots, robots, walk
from mjxbiped.rollout import Record

REPO = pathlib.Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def test_batch_with_a_variant_that_falls_at_once(tmp_path):
  # Mass scale 0.02 falls on the first step; it is instance 0, the plotted one.
  out = tmp_path / "fv"
  r = subprocess.run([sys.executable, "eval.py", "--policy", "heuristic", "--robot", "spring_flamingo",
                      "--mass-scale", "0.02,1.0", "--duration", "2", "--out", str(out)],
                     capture_output=True, text=True, cwd=REPO, env={**os.environ, "JAX_PLATFORMS": "cpu"},
                     timeout=600)
  assert r.returncode == 0, r.stderr[-3000:]
  assert "Traceback" not in r.stderr
  records = json.loads((out / "metrics.json").read_text())
  assert [rec["mass_scale"] for rec in records] == [0.02, 1.0]
  assert records[0]["fell"] is True and records[1]["fell"] is False
  assert (out / "metrics.csv").read_text().count("\n") == 3
  notes = [line for line in r.stdout.splitlines() if line.startswith("eval.py: note: instance 0 fell")]
  assert len(notes) == 1 and "no stick diagram or time series to draw" in notes[0], r.stdout
  assert not any((out / name).exists() for name in eval_cli.PLOTS)


def record(fail_at=None, n=60, dt=0.02):
  g = robots.geometry(robots.get_robot("spring_flamingo"))
  task = ctl.Task(swing_time=0.3, step_length=0.3, desired_speed=0.7, initial_speed=0.4, ankle_control=1.0)
  q0, v0 = (np.asarray(a) for a in ctl.standing_start(g, task))
  t = dt * np.arange(1, n + 1)
  qpos = np.tile(q0, (n, 1))
  qpos[:, 0] += 0.7 * t
  alive = np.arange(n) < (n if fail_at is None else fail_at)
  return Record(time=t, qpos=qpos, qvel=np.tile(v0, (n, 1)), state=5 + (np.arange(n) // 8) % 4,
                param=np.full(n, 0.14), step_length=np.full(n, 0.3), alive=alive)


@pytest.mark.parametrize("fail_at", [None, 40, 1, 0])
def test_plot_walk_draws_what_was_walked(tmp_path, capsys, fail_at):
  """The plotted instance's stick diagram shows its last seconds alive, the time series its
  whole record; one that fell before its first sample writes nothing (and leaves no stale plot)."""
  for name in eval_cli.PLOTS:
    (tmp_path / name).write_bytes(b"an earlier run's plot")
  written = eval_cli.plot_walk(record(fail_at), walk.Instance(), tmp_path, "u", "instance 3: test", 3)
  note = capsys.readouterr().out
  if fail_at == 0:
    assert written == [] and "eval.py: note: instance 3 fell" in note
    assert not any((tmp_path / name).exists() for name in eval_cli.PLOTS)
  else:
    assert written == list(eval_cli.PLOTS) and "note" not in note
    assert all((tmp_path / name).read_bytes().startswith(PNG) for name in written)


def test_plot_walk_ends_at_the_fall(tmp_path, monkeypatch):
  """A fallen walk that diverged and restarted (its time from 0 again) is drawn to its fall."""
  rec = record(40)
  rec = rec._replace(time=np.where(np.arange(60) < 50, rec.time, rec.time - rec.time[50]))
  drawn = []
  draw = plots.time_series
  monkeypatch.setattr(plots, "time_series", lambda r, *a, **k: drawn.append(np.asarray(r.time)) or draw(r, *a, **k))
  eval_cli.plot_walk(rec, walk.Instance(), tmp_path, "u", "instance 3: test", 3)
  assert len(drawn) == 2 and all(np.all(np.diff(t) > 0) and t[-1] == rec.time[40] for t in drawn)


def test_heatmap_of_a_grid_where_nothing_walks(tmp_path):
  # Mean speed of those walking is NaN in every cell when every learner fell.
  path = plots.heatmap(np.full((2, 3), np.nan), [0.8, 1.0, 1.2], [0.9, 1.1], tmp_path / "h.png",
                       "mass scale", "length scale", "mean speed (m/s)", "none walking")
  assert path.read_bytes().startswith(PNG)
