"""The figures are written from a synthetic walk: the standing start, advanced and perturbed."""

import numpy as np
import pytest

from mjxbiped import controller as ctl
from mjxbiped import plots, robots
from mjxbiped.rollout import Record

PNG = b"\x89PNG\r\n\x1a\n"


def synthetic_record(n=60, dt=0.02, fail_at=None):
  g = robots.geometry(robots.get_robot("spring_flamingo"))
  task = ctl.Task(swing_time=0.3, step_length=0.3, desired_speed=0.7, initial_speed=0.4, ankle_control=1.0)
  q0, v0 = (np.asarray(a) for a in ctl.standing_start(g, task))
  rng = np.random.default_rng(0)
  t = dt * np.arange(1, n + 1)
  qpos = q0 + 0.02 * rng.standard_normal((n, 9))
  qpos[:, 0] = 0.7 * t
  alive = np.ones(n, bool) if fail_at is None else np.arange(n) < fail_at
  rec = Record(time=t, qpos=qpos, qvel=v0 + 0.05 * rng.standard_normal((n, 9)),
               state=5 + (np.arange(n) // 8) % 4, param=0.14 + 0.01 * rng.standard_normal(n),
               step_length=np.full(n, 0.3), alive=alive)
  return g, rec


def is_png(path):
  data = path.read_bytes()
  return len(data) > 1000 and data.startswith(PNG)


@pytest.mark.parametrize("fail_at", [None, 40])
def test_plots_write_png(tmp_path, fail_at):
  g, rec = synthetic_record(fail_at=fail_at)
  stick = plots.stick_diagram(g, rec.qpos, rec.time, tmp_path / "stick.png", alive=rec.alive)
  series = plots.time_series(rec, tmp_path / "sub" / "series.png", 0.7, float(g.hip_height))
  assert is_png(stick) and is_png(series)


def test_stick_diagram_of_time_summed_step_by_step(tmp_path):
  """C MuJoCo sums its time step by step: 3.0 to 4.99999999999967 s in a 5 s walk's last 2 s,
  sampled every 10 steps. Each frame drawn is a sample (the search of the frame times gave one
  past the last)."""
  t = np.cumsum(np.full(2500, 0.002))[9::10]
  t = t[t >= 3.0 - 1e-9]
  assert len(t) == 101 and np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, 0.1))[-1] == len(t)  # the premise
  g, rec = synthetic_record(n=len(t))
  path = plots.stick_diagram(g, rec.qpos, t, tmp_path / "stick.png", alive=rec.alive)
  assert is_png(path)


def test_stick_diagram_refuses_unknown_leg(tmp_path):
  g, rec = synthetic_record()
  with pytest.raises(ValueError, match="leg"):
    plots.stick_diagram(g, rec.qpos, rec.time, tmp_path / "x.png", leg="middle")


def png_size(path):
  data = path.read_bytes()
  return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


@pytest.mark.parametrize("n_conditions", [2, 9])
def test_learning_curves_write_png(tmp_path, n_conditions):
  # A few conditions share one axes; a grid sweep gets a panel each (3 × 3 here, 2.6 in wide).
  rng = np.random.default_rng(1)
  curves = {f"mass_scale={m}, length_scale={k}": np.where(rng.random((4, 12)) < 0.8, rng.random((4, 12)) * 100, np.nan)
            for m, k in zip(range(n_conditions), range(n_conditions))}
  path = plots.learning_curves(curves, tmp_path / "curves.png", 100.0, 12)
  assert is_png(path)
  assert png_size(path)[0] == (960 if n_conditions == 2 else round(3 * 2.6 * 120))
