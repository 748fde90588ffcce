"""The paper's figures from recorded walks (host side, matplotlib's Agg canvas, no pyplot).

`stick_diagram` is Fig. 9 (stick figure of the gait, one leg shown); `time_series` is
Figs. 10/13 (state machine, hip height, hip speed, step length and swing parameter vs time).
Both take numpy data as `walk.run_heuristic` records it, for one instance, and write a PNG.
Every figure is saved through `_save`, which wraps titles and labels to the room they have.
"""

from __future__ import annotations

import pathlib
import textwrap
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullLocator

from mjxbiped import kinematics as kin
from mjxbiped import kinematics3d as k3
from mjxbiped import terrain
from mjxbiped.robots import CONTACT_RADIUS, Geometry

LEG_INDEX = {"right": 0, "left": 1}


def _figure(width, height):
  fig = Figure(figsize=(width, height), layout="constrained")
  FigureCanvasAgg(fig)
  return fig


def _wrap(text, renderer, room: float):
  """Re-wraps `text` (each of its lines) until it spans at most `room` pixels along its reading
  direction."""
  vertical = text.get_rotation() % 180 == 90
  span = lambda: (lambda b: b.height if vertical else b.width)(text.get_window_extent(renderer))
  lines = text.get_text().split("\n")
  chars = max(map(len, lines))
  while span() > room and chars > 6:
    chars = max(6, min(chars - 1, int(chars * room / span())))
    text.set_text("\n".join(textwrap.fill(line, chars) for line in lines))


def _fit_text(fig):
  """Wraps the figure's title and labels to its width (height, for a vertical one), each axes'
  title and x label to the axes' width and its y label to the axes' height: a long title
  otherwise runs off the canvas or over the next panel."""
  renderer = fig.canvas.get_renderer()
  fig.draw_without_rendering()  # the constrained layout, to measure the axes
  pad = 8  # px: the canvas margin constrained layout keeps
  room = [(fig._suptitle, fig.bbox.width - 2 * pad), (fig._supxlabel, fig.bbox.width - 2 * pad),
          (fig._supylabel, fig.bbox.height - 2 * pad)]
  for ax in fig.axes:
    box = ax.get_window_extent(renderer)
    room += [(ax.title, box.width), (ax.xaxis.label, max(box.width, 60)), (ax.yaxis.label, max(box.height, 60))]
  for text, px in room:
    if text is not None and text.get_text():
      _wrap(text, renderer, px)


def _save(fig, path, title):
  fig.suptitle(title)
  _fit_text(fig)
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=120)
  return path


def _alive_prefix(alive, n):
  """Number of leading samples before the failure (`alive` is monotone: once failed, failed)."""
  if alive is None:
    return n
  alive = np.asarray(alive, bool)
  return n if alive.all() else int(np.argmin(alive))


def _sticks(g: Geometry, q, leg: int):
  """(frames, 7, 2) polyline per frame: body top → hip → knee → ankle → heel → toe → ankle.

  Heel and toe are the soles below the contact spheres, so a planted foot touches z = 0.
  """
  def one(q):
    p = kin.legs(g, q)[leg]
    sole = kin.rot(p.foot_angle, 0.0, -CONTACT_RADIUS)
    top = q[:2] + kin.rot(q[2], 0.0, 2 * g.body_com)
    return jnp.stack([top, q[:2], p.knee, p.ankle, p.heel + sole, p.toe + sole, p.ankle])
  return np.asarray(jax.vmap(one)(jnp.asarray(q, jnp.float32)))


def stick_diagram(geometry_np: Geometry, qpos_series, time_series, path, every=0.1, leg="left",
                  alive=None, title="Stick diagram of the gait (one leg shown)", ground=None):
  """Fig. 9: body and one leg every `every` s (samples while `alive`, if given) over the ground
  line: the floor, or the uneven ground's planks of heights `ground` (`terrain.profile`)."""
  if leg not in LEG_INDEX:
    raise ValueError(f"leg must be one of {', '.join(LEG_INDEX)}, got {leg!r}")
  t = np.asarray(time_series, np.float64)
  n = _alive_prefix(alive, len(t))
  if n == 0:
    raise ValueError("stick_diagram: no alive samples to draw")
  t = t[:n]
  # The first sample of each `every`-long interval from t[0]: always an index of `t` (a search
  # for the interval starts up to t[-1] + 1e-9 gave len(t) where rounding put the last start
  # just past the last sample, as C MuJoCo's time, summed step by step, does).
  bins = np.floor((t - t[0]) / every + 1e-6)
  frames = np.flatnonzero(np.diff(bins, prepend=-1.0) > 0)
  g = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), geometry_np)
  pts = _sticks(g, np.asarray(qpos_series)[frames], LEG_INDEX[leg])
  x0, x1 = pts[..., 0].min() - 0.1, pts[..., 0].max() + 0.1
  z1 = max(pts[..., 1].max(), 0.0) + 0.05
  width = float(np.clip(3.0 * (x1 - x0), 6.0, 24.0))
  fig = _figure(width, width * (z1 + 0.05) / (x1 - x0) + 0.8)
  ax = fig.add_subplot()
  if ground is None:
    ax.axhline(0.0, color="0.3", lw=1.5)
  else:  # the plank tops, edges vertical, sampled every mm
    xs = np.arange(x0, x1, 1e-3)
    ax.plot(xs, terrain.height_at(np.asarray(ground), xs), color="0.3", lw=1.5, drawstyle="steps-post")
  for p in pts:
    ax.plot(p[:2, 0], p[:2, 1], color="0.55", lw=1.2)  # body
    ax.plot(p[1:, 0], p[1:, 1], color="C0", lw=0.9)  # leg and foot
    ax.plot(*p[1], "k.", ms=3)  # hip
  ax.set(xlim=(x0, x1), ylim=(-0.05, z1), xlabel="forward position x (m)", ylabel="height z (m)")
  ax.set_aspect("equal")
  return _save(fig, path, f"{title}, {leg} leg, every {every:g} s")


def time_series(rec_one, path, desired_speed, desired_hip_height, param_label="x_ha^f (m)",
                title="Walking time series"):
  """Figs. 10/13: stacked state, hip height, hip speed, step length, swing parameter vs time.

  `rec_one` is a `rollout.Record` of one instance (numpy, leading time axis); samples after
  the failure are left out and the failure time is marked by a red vertical line.
  """
  t = np.asarray(rec_one.time, np.float64)
  n = _alive_prefix(rec_one.alive, len(t))
  panels = [
      ("state", rec_one.state, None),
      ("hip height (m)", np.asarray(rec_one.qpos)[:, 1], desired_hip_height),
      ("hip velocity ẋ (m/s)", np.asarray(rec_one.qvel)[:, 0], desired_speed),
      ("step length (m)", rec_one.step_length, None),
      (param_label, rec_one.param, None),
  ]
  fig = _figure(8.0, 9.0)
  axes = fig.subplots(len(panels), 1, sharex=True)
  for ax, (label, y, desired) in zip(axes, panels):
    y = np.asarray(y)[:n]
    if label == "state":
      ax.step(t[:n], y, where="post", color="k", lw=1.0)
      ax.set(yticks=[5, 6, 7, 8], ylim=(4.5, 8.5))
    else:
      ax.plot(t[:n], y, color="k", lw=1.0)
    if desired is not None:
      ax.axhline(float(desired), color="C0", ls="--", lw=1.0, label="desired")
      ax.legend(loc="lower right", fontsize="small")
    if n < len(t):
      ax.axvline(t[n], color="C3", lw=1.0, label="failure")
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
  axes[-1].set(xlabel="time (s)", xlim=(t[0], t[-1]))
  return _save(fig, path, title if n == len(t) else f"{title} (failed at {t[n]:.2f} s)")


def frontal_series(geometry_np, rec_one, path, title="The frontal plane"):
  """The frontal plane of a 3D walk (one instance, as `walk.run_heuristic` records it): lateral
  hip speed and body roll against time, and the step width (the ankles' distance along y) of
  each stride at its touch-down (state 5 → 7 or 6 → 8)."""
  t, alive = np.asarray(rec_one.time, np.float64), np.asarray(rec_one.alive, bool)
  n = _alive_prefix(alive, len(t))
  if n == 0:
    raise ValueError("frontal_series: no alive samples to draw")
  g = jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), geometry_np)
  q = jnp.asarray(np.asarray(rec_one.qpos)[:n], jnp.float32)
  roll = np.asarray(jax.vmap(lambda x: k3.rpy(k3.quat_mat(x[3:7]))[0])(q))
  ankles_y = np.asarray(jax.vmap(lambda x: jnp.stack([leg.ankle[1] for leg in k3.legs(g, x)]))(q))
  state = np.asarray(rec_one.state)[:n]
  landed = np.flatnonzero(np.isin(state[1:], (7, 8)) & ~np.isin(state[:-1], (7, 8))) + 1
  fig = _figure(8, 6.5)
  axes = fig.subplots(3, 1, sharex=True)
  axes[0].plot(t[:n], np.asarray(rec_one.qvel)[:n, 1], color="k", lw=1)
  axes[0].set_ylabel("lateral hip\nspeed ẏ (m/s)")
  axes[1].plot(t[:n], np.degrees(roll), color="k", lw=1)
  axes[1].set_ylabel("body roll (°)")
  axes[2].plot(t[landed], np.abs(ankles_y[landed, 0] - ankles_y[landed, 1]), "o-", color="k", ms=3, lw=0.8)
  axes[2].axhline(float(g.step_width), color="tab:blue", ls="--", lw=1, label="desired")
  axes[2].set_ylabel("step width (m)")
  axes[2].legend(loc="lower right", fontsize=8)
  axes[2].set_xlabel("time (s)")
  for ax in axes:
    ax.grid(alpha=0.3)
  return _save(fig, path, title)


def _median_band(ax, c, target_s, color, label):
  """One condition's median and quartile band of seconds walked per trial."""
  c = np.array(c, np.float64)
  reached = np.maximum.accumulate(np.nan_to_num(c, nan=0.0) >= target_s - 1e-6, axis=1)
  c = np.where(reached & np.isnan(c), target_s, c)
  trials = np.arange(1, c.shape[1] + 1)
  with warnings.catch_warnings():  # trials no learner ran are all-NaN columns: left blank
    warnings.simplefilter("ignore", RuntimeWarning)
    q25, q50, q75 = (np.nanpercentile(c, q, axis=0) for q in (25, 50, 75))
  ok = ~np.isnan(q50)
  ax.plot(trials[ok], q50[ok], color=color, lw=1.5, label=f"{label} (median, n={c.shape[0]})")
  ax.fill_between(trials[ok], q25[ok], q75[ok], color=color, alpha=0.2, lw=0)
  ax.axhline(target_s, color="0.4", ls="--", lw=1.0)
  ax.grid(alpha=0.3)


def _log_ticks(lo: float, hi: float) -> list[int]:
  """1, 2, 5, 10, 20, ... within [lo, hi]: whole-number ticks of a log axis."""
  return [m * 10 ** e for e in range(len(str(int(hi)))) for m in (1, 2, 5) if lo <= m * 10 ** e <= hi]


def _trial_axis(ax, last: int, log: bool):
  """Trials 1 to `last` (at least 2) with whole-number ticks; `log`: a log axis, where most
  learners are done within the first few of many trials."""
  last = max(int(last), 2)
  if log:
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(_log_ticks(1, last)))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
  else:
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
  ax.set_xlim(1, last)


def learning_curves(curves: dict, path, target_s: float, limit: int, title="Learning curves",
                    overlay_max: int = 6):
  """Figs. 5/7/8/12: seconds walked per trial, median and quartile band across seeds, per
  condition. `curves` maps a label to a (seeds, trials) array (NaN where not run); a learner
  that reached the target counts as walking it in every later trial. Up to `overlay_max`
  conditions share one axes; more (a grid sweep) get one small panel each, on a log trial axis.
  The trial axis ends at the last trial any learner ran."""
  title = f"{title} (band: quartiles; trial limit {limit})"
  ran = [np.flatnonzero(~np.isnan(np.asarray(c, np.float64)).all(axis=0)) for c in curves.values()]
  last = max((int(r[-1]) + 1 for r in ran if len(r)), default=limit)
  if len(curves) <= overlay_max:
    fig = _figure(8.0, 4.5)
    ax = fig.add_subplot()
    for i, (label, c) in enumerate(curves.items()):
      _median_band(ax, c, target_s, f"C{i}", label)
    ax.set(xlabel="trial", ylabel="time walked (s)", ylim=(0, target_s * 1.05))
    _trial_axis(ax, last, log=False)
    ax.legend(loc="upper left", fontsize="small")
    return _save(fig, path, title)
  cols = int(np.ceil(np.sqrt(len(curves))))
  rows = -(-len(curves) // cols)
  lines = max(label.count(", ") + 1 for label in curves)
  fig = _figure(2.6 * cols, (1.7 + 0.15 * lines) * rows + 0.6)
  axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False).ravel()
  for ax, (label, c) in zip(axes, curves.items()):
    _median_band(ax, c, target_s, "C0", label)
    ax.set_title(label.replace(", ", "\n"), fontsize="x-small")  # one swept value a line
    ax.set(ylim=(0, target_s * 1.05))
  _trial_axis(axes[0], last, log=True)  # shared by every panel
  for ax in axes[len(curves):]:
    ax.set_axis_off()
  fig.supxlabel("trial (log scale)")
  fig.supylabel("time walked (s): median, quartile band")
  return _save(fig, path, title)


def stride_sequences(log, trials, path, action_label="x_ha^f (m)", title="Actions and velocity per trial"):
  """Fig. 6: the action and hip velocity ẋ⁺ at each stride start of chosen trials of one
  learner. `log` is its (strides, 4) stride log: trial, time in trial, action value, ẋ⁺."""
  log = np.asarray(log)
  log = log[~np.isnan(log[:, 0])]
  fig = _figure(8.0, 6.0)
  axes = fig.subplots(2, 1, sharex=True)
  for i, trial in enumerate(trials):
    rows = log[log[:, 0] == trial]
    if not len(rows):
      continue
    axes[0].step(rows[:, 1], rows[:, 2], where="post", color=f"C{i}", label=f"trial {trial}")
    axes[1].plot(rows[:, 1], rows[:, 3], ".-", color=f"C{i}", ms=3, lw=0.8)
  axes[0].set_ylabel(action_label)
  axes[0].legend(loc="lower left", bbox_to_anchor=(0, 1), fontsize="small", ncol=min(len(trials), 6),
                 frameon=False)  # above the axes, off the data
  axes[1].set(xlabel="time in trial (s)", ylabel="ẋ⁺ at stride start (m/s)")
  for ax in axes:
    ax.grid(alpha=0.3)
  return _save(fig, path, title)


def heatmap(values, xs, ys, path, xlabel: str, ylabel: str, cbar_label: str, title: str, fmt="{:.2f}",
            vmin=None, vmax=None, counts=False):
  """A grid of values (rows: ys, columns: xs) with every cell annotated; NaN cells blank.
  `counts` (trials, ≥ 1): a log colour scale ticked in whole numbers, so that 2 and 12 trials
  differ as much in colour beside 101 as they do in a map without it."""
  values = np.asarray(values, np.float64)
  fig = _figure(max(4.0, 1.2 + 0.75 * len(xs)), max(3.0, 1.0 + 0.55 * len(ys)))
  ax = fig.add_subplot()
  scale = dict(norm=LogNorm(vmin, vmax)) if counts else dict(vmin=vmin, vmax=vmax)
  im = ax.imshow(values, origin="lower", cmap="viridis", aspect="auto", **scale)
  ax.set_xticks(range(len(xs)), [f"{x:.4g}" for x in xs])  # 1.075, not 1.07 (nor 0.971429)
  ax.set_yticks(range(len(ys)), [f"{y:.4g}" for y in ys])
  ax.set(xlabel=xlabel, ylabel=ylabel)
  for (i, j), v in np.ndenumerate(values):
    if np.isfinite(v):
      light = not im.norm(v) >= 0.5  # white text on the dark half of the colour scale
      ax.text(j, i, fmt.format(v), ha="center", va="center", fontsize="small", color="w" if light else "k")
  bar = fig.colorbar(im, ax=ax, label=cbar_label)
  if counts:
    lo, hi = im.get_clim()
    bar.set_ticks(_log_ticks(lo, hi), labels=[f"{t:g}" for t in _log_ticks(lo, hi)])
    bar.minorticks_off()
  return _save(fig, path, title)


def grid_heatmap(table, key: str, ms, ls, path, cbar_label: str, title: str, **kw):
  """`heatmap` of `row[key]` over a mass × length grid, `table` one row per cell, mass-major
  (`results.on_grid` over mass_scale, then length_scale); rows of the map: length scales."""
  values = np.asarray([row[key] for row in table], np.float64).reshape(len(ms), len(ls)).T
  return heatmap(values, ms, ls, path, "mass scale", "length scale", cbar_label, title, **kw)


def cause_map(table, ms, ls, path, title: str, fraction="walking_fraction", label="walk"):
  """Over a mass × length grid (`grid_heatmap`'s table, with `replay.grid_table`'s
  dominant_cause and dominant_cause_share): each cell coloured by the most frequent reason its
  walks (or trials) ended, annotated with that cause's share of them and `row[fraction]` (by
  default the fraction that walked on)."""
  causes = [row["dominant_cause"] for row in table]
  names = sorted(set(causes), key=lambda n: (n != "none", n))  # "none": every walk walked
  idx = np.asarray([names.index(c) for c in causes], np.float64).reshape(len(ms), len(ls)).T
  fig = _figure(max(4.5, 1.8 + 0.8 * len(ms)), max(3.0, 1.0 + 0.6 * len(ls)))
  ax = fig.add_subplot()
  palette = ["#d9d9d9", "#1f77b4", "#d62728", "#ff7f0e", "#9467bd", "#2ca02c", "#8c564b", "#e377c2", "#17becf"]
  cmap = ListedColormap([palette[i % len(palette)] for i in range(len(names))])
  im = ax.imshow(idx, origin="lower", cmap=cmap, aspect="auto", vmin=-0.5, vmax=len(names) - 0.5)
  ax.set_xticks(range(len(ms)), [f"{x:.4g}" for x in ms])
  ax.set_yticks(range(len(ls)), [f"{y:.4g}" for y in ls])
  ax.set(xlabel="mass scale", ylabel="length scale")
  cells = np.arange(len(table)).reshape(len(ms), len(ls)).T
  for (i, j), k in np.ndenumerate(cells):
    row = table[k]
    text = (f"{label} {row[fraction]:.0%}" if row["dominant_cause"] == "none" else
            f"{row['dominant_cause_share']:.0%}\n{label} {row[fraction]:.0%}")
    ax.text(j, i, text, ha="center", va="center", fontsize="x-small")
  bar = fig.colorbar(im, ax=ax, label="most frequent end of a walk")
  bar.set_ticks(range(len(names)), labels=["none (all walked)" if n == "none" else n for n in names])
  bar.minorticks_off()
  return _save(fig, path, title)


def disturbance_curves(curves: dict, xlabel: str, path, title: str):
  """Fraction of walkers that walk the whole duration against a disturbance's magnitude, one
  line per group (e.g. the learners and the LIP heuristic): `curves` label → (magnitudes,
  fractions); the 50 % line drawn, where the half-fall magnitudes are read."""
  fig = _figure(6.0, 3.8)
  ax = fig.add_subplot()
  for label, (x, y) in curves.items():
    ax.plot(x, y, marker="o", label=label)
  ax.axhline(0.5, color="0.6", lw=0.8, ls="--")
  ax.set(xlabel=xlabel, ylabel="fraction walking the whole walk", ylim=(-0.03, 1.03))
  ax.legend(loc="best", fontsize="small")
  return _save(fig, path, title)
