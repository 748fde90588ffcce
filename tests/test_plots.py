"""The figures are written from a synthetic walk (the standing start, advanced and perturbed)
and synthetic learning data; each kind fits its canvas."""

import importlib.util
import pathlib

import jax
import numpy as np
import pytest
from matplotlib.text import Text

from mjxbiped import controller as ctl
from mjxbiped import plots, robots, terrain, tracking
from mjxbiped.rollout import Record

REPO = pathlib.Path(__file__).resolve().parents[1]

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


@pytest.mark.parametrize("fail_at, ground", [(None, None), (40, None), (None, 0.05)])
def test_plots_write_png(tmp_path, fail_at, ground):
  g, rec = synthetic_record(fail_at=fail_at)
  if ground:  # over the uneven ground's steps, beyond its flat first metre
    rec = rec._replace(qpos=rec.qpos + np.r_[2.0, np.zeros(8)])
    ground = terrain.profile(ground, 1)
  stick = plots.stick_diagram(g, rec.qpos, rec.time, tmp_path / "stick.png", alive=rec.alive, ground=ground)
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


# --- every figure fits its canvas ---------------------------------------------------------------


@pytest.fixture
def figures(monkeypatch):
  """Every figure saved through `plots._save`, drawn once more after its save: [(figure, the
  text artists that draw drew)]."""
  drawn, kept, save, draw = [], [], plots._save, Text.draw

  def spy(self, renderer):
    drawn.append(self)
    return draw(self, renderer)

  def keep(fig, path, title):
    out = save(fig, path, title)
    drawn.clear()
    fig.canvas.draw()
    kept.append((fig, [t for t in drawn if t.get_visible() and t.get_text().strip()]))
    return out

  monkeypatch.setattr(Text, "draw", spy)
  monkeypatch.setattr(plots, "_save", keep)
  return kept


def outside(fig, texts):
  """The texts whose extent leaves the canvas (1 px of slack)."""
  r, box = fig.canvas.get_renderer(), fig.bbox
  def out(t):
    e = t.get_window_extent(r)
    return e.x0 < box.x0 - 1 or e.y0 < box.y0 - 1 or e.x1 > box.x1 + 1 or e.y1 > box.y1 + 1
  return [t.get_text() for t in texts if out(t)]


def overlapping(fig, texts):
  """Pairs of texts whose extents overlap (by more than 1 px each way)."""
  r = fig.canvas.get_renderer()
  boxes = [(t.get_text(), t.get_window_extent(r).expanded(1, 1).padded(-1)) for t in texts]
  return [(a, b) for i, (a, p) in enumerate(boxes) for b, q in boxes[i + 1:] if p.overlaps(q)]


def whole_ticks(axis):
  lo, hi = sorted(axis.get_view_interval())
  ticks = [v for v in axis.get_majorticklocs() if lo - 1e-9 <= v <= hi + 1e-9]
  return len(ticks) >= 2 and all(float(v).is_integer() for v in ticks)


def curves_of(n_conditions, seeds=8, limit=100, rng=None):
  """Curves of learners that mostly reach 100 s within 10 trials, one of them never."""
  rng = rng or np.random.default_rng(2)
  out = {}
  for c in range(n_conditions):
    curve = np.full((seeds, limit), np.nan)
    for k in range(seeds):
      n = limit if k == 0 and c % 3 == 0 else int(rng.integers(2, 12))
      curve[k, :n] = rng.random(n) * 30
      if n < limit:
        curve[k, n - 1] = 100.0
    out[f"robot=spring_flamingo, mass_scale={0.7 + 0.15 * c:g}, length_scale=1.075"] = curve
  return out


def study_plot():
  spec = importlib.util.spec_from_file_location("frozen_replay_study", REPO / "scripts/frozen_replay_study.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module.plot


def test_every_figure_fits_its_canvas(tmp_path, figures):
  """Each kind of figure, with the titles and labels its callers give it, on synthetic data:
  no text leaves the canvas or runs into another, and counts (trials) tick whole numbers."""
  g, rec = synthetic_record(n=100)  # 2 s, as eval.py draws: the narrowest stick diagram
  what = "learner 12 (seed 60012), greedy"
  plots.stick_diagram(g, rec.qpos, rec.time, tmp_path / "stick.png", alive=rec.alive,
                      title=f"spring_flamingo, {what}, 0.0–2.0 s, before the fall")
  plots.time_series(rec, tmp_path / "series.png", 0.7, float(g.hip_height), "u: x_ha^f (m)",
                    title=f"spring_flamingo, {what}, 0–100 s")
  on, off = (next(iter(curves_of(1, 4, 20, np.random.default_rng(s)).values())) for s in (2, 3))
  plots.learning_curves({"ankle_control=True": on[:, :15], "ankle_control=False": off}, tmp_path / "curves.png",
                        100.0, 20, title="default: s1")
  plots.learning_curves(curves_of(10), tmp_path / "grid_curves.png", 100.0, 100, title="robustness_grid: s1")
  log = np.array([[t, 0.1 * s, 0.02 + 0.18 * (s % 2), 0.7 + 0.3 * (s % 2)] for t in (1, 5, 6) for s in range(40)])
  plots.stride_sequences(log, [1, 5, 6], tmp_path / "strides.png", action_label="u: x_ha^f (m)",
                         title="learner 0 (seed 60000): actions and ẋ⁺ per stride")
  table = [dict(mass_scale=m, length_scale=k, median=2.0 + 9.5 * (k < 0.9) + m) for m in (0.7, 1.0) for k in (0.85, 1.075)]
  plots.grid_heatmap(table, "median", [0.7, 1.0], [0.85, 1.075], tmp_path / "heat.png",
                     "median trials to 100 s (not reached: 101)", "spring_flamingo, s1, 16 seeds per cell",
                     fmt="{:g}", vmin=2, vmax=101, counts=True)
  causes = [dict(mass_scale=m, length_scale=k, walking_fraction=0.25 * (m + k > 1.8), dominant_cause=c,
                 dominant_cause_share=0.75) for (m, k), c in zip([(m, k) for m in (0.6, 0.94, 1.4) for k in (0.8, 1.2)],
                                                                ["V_u+Z_l", "Z_l", "V_u", "none", "lateral speed", "none"])]
  plots.cause_map(causes, [0.6, 0.94, 1.4], [0.8, 1.2], tmp_path / "causes.png",
                  "spring_flamingo: 64 walk(s) of the LIP heuristic: why walks ended")
  plots.disturbance_curves({"learners (s1)": ([0, 2, 4, 6], [1.0, 0.9, 0.4, 0.0]),
                            "LIP heuristic": ([0, 2, 4, 6], [1.0, 1.0, 0.0, 0.0])}, "push (N s, forward)",
                           tmp_path / "push.png", "walking 100 s against the push")
  s = dict(time=np.arange(40.0), commanded=np.repeat([0.6, 0.85, 0.55, 0.75, 0.65], 8), mean_speed=np.full(40, 0.7),
           vpcom=np.full(40, 0.7))
  name = "0:0.6,8:0.85,16:0.55,24:0.75,32:0.65"
  tracking.figure({("s3_speed (s3_speed_m2)", name): (s, "RMS ẋ′ 0.081 m/s (seed 60003, the median)"),
                   ("LIP heuristic (m2)", name): (s, "RMS ẋ′ 0.152 m/s")}, {name: 40.0}, tmp_path / "tracking.png",
                  "ẋ_d and speeds per stride (RMS from stride 3 after a change)")
  batch = jax.tree.map(lambda x: np.asarray(x)[None], rec)
  study_plot()(batch, batch, 0, f"{what}, learning off, dt 0.002 s", tmp_path / "gait.png", 1.0, 3.0)
  assert len(figures) == 10
  bad = [(fig.get_suptitle(), outside(fig, texts), overlapping(fig, texts)) for fig, texts in figures
         if outside(fig, texts) or overlapping(fig, texts)]
  assert all(texts for _, texts in figures) and not bad, bad
  curves, grid, heat = figures[2][0], figures[3][0], figures[5][0]
  assert whole_ticks(curves.axes[0].xaxis) and curves.axes[0].get_xlim() == (1, 20)
  assert grid.axes[0].get_xscale() == "log" and whole_ticks(grid.axes[0].xaxis)
  assert grid.axes[0].get_xlim() == (1, 100)  # the learner that never reached 100 s ran them all
  assert whole_ticks(heat.axes[1].yaxis)  # the colour bar of trial counts
  for name in ("curves", "grid_curves", "stick", "tracking"):
    assert is_png(tmp_path / f"{name}.png")
