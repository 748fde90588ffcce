"""Do the saved learners' greedy policies walk outside the trajectory they learned on?

Each learner of a checkpoint walks from its standing start with learning off, for --duration
seconds: on MJX (float32) at the run's time step, on C MuJoCo at the same step (controller,
state machine and CMAC lookup in float64, `reference.walk_batch`) and on MJX at half the step.
Per learner: the time walked in each, and where C and MJX first choose different actions
(stride, time, the two actions); per condition of the run, the fractions that walk. Writes
DIR/study.json, DIR/table.md, DIR/gait.png (one learner's hip height, hip speed and actions in
both engines, overlaid) and, for a mass × length grid, DIR/grid_c_walks_ROBOT.png.

  python scripts/frozen_replay_study.py --checkpoint tests/fixtures/s1_b20_run/checkpoints \\
      --out results/frozen_replay/s1_cpu
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import pathlib
import sys
import time

import jax
import numpy as np

from mjxbiped import checkpoint, cli, plots, replay, results, walk

RECORD_EVERY = 10  # physics steps per sample: a hand-over (0.03 s) spans at least one sample
HANDOVER, SINGLE = (7, 8), (5, 6)  # the paper's state numbers
ENGINES = ("mjx", "c", "mjx_half_dt")


def strides(rec, i):
  """(time, action) at each stride start of instance i while alive, from its sampled states:
  the first sample, then each single support that follows a hand-over."""
  s, p, t, alive = (np.asarray(getattr(rec, f))[i] for f in ("state", "param", "time", "alive"))
  starts = [0] + [j for j in range(1, len(s)) if s[j] in SINGLE and s[j - 1] in HANDOVER]
  return [(float(t[j]), float(p[j])) for j in starts if alive[j]]


def first_difference(a, b, tol=1e-6):
  """Index (0: the first) of the first stride whose actions differ (or where one walk ends),
  else None."""
  for j, ((_, u), (_, v)) in enumerate(zip(a, b)):
    if abs(u - v) > tol:
      return j
  return None if len(a) == len(b) else min(len(a), len(b))


def condition_labels(who, learners):
  """Per learner, its condition as the fields that differ between the run's conditions
  (e.g. "robot=m2, mass_scale=0.7, length_scale=1.0"); "" where the run has one."""
  conds = [dataclasses.asdict(c) for c in who.conditions]
  own = lambda c: {**c, "ankle_gain": None} if c["ankle_gain"] == walk.Instance(c["robot"]).ankle_gain else c
  varied = [f for f in conds[0] if len({repr(own(c)[f]) for c in conds}) > 1]  # a robot's own gain goes with it
  return [", ".join(f"{f}={conds[who.cond[k]][f]}" for f in varied) for k in learners]


def tally(rows):
  """The fraction of `rows` whose walk did not fall, per engine; where the rows say whether
  the learner was done under the frozen target, also how many were and the fraction of those."""
  walks = lambda rs: {e: float(np.mean([r["walks"][e] for r in rs])) if rs else None for e in ENGINES}
  out = dict(learners=len(rows), walks_fraction=walks(rows))
  if rows and "done" in rows[0]:
    done = [r for r in rows if r["done"]]
    out.update(done=len(done), done_walks_fraction=walks(done))
  return out


def by_condition(rows):
  """`tally` per condition, in the run's order of conditions; [] for a run of one."""
  labels = list(dict.fromkeys(r["condition"] for r in rows))
  return [] if labels == [""] else [dict(condition=c, **tally([r for r in rows if r["condition"] == c])) for c in labels]


def grid_maps(who, rows, duration, out):
  """Where the run's conditions form a mass × length grid: per robot, a heatmap of the fraction
  of each cell's learners (those done, under the frozen target) whose policy walks in C MuJoCo."""
  insts = [who.conditions[who.cond[r["learner"]]] for r in rows]
  ms, ls = sorted({i.mass_scale for i in insts}), sorted({i.length_scale for i in insts})
  if len(ms) < 2 or len(ls) < 2:
    return []
  recs = [dict(r, robot=i.robot, mass_scale=i.mass_scale, length_scale=i.length_scale) for r, i in zip(rows, insts)]
  done = "done" in rows[0]

  def cell(rs):
    t = tally(rs)
    return dict(c=t["done_walks_fraction" if done else "walks_fraction"]["c"])

  paths = []
  for robot in dict.fromkeys(i.robot for i in insts):
    table = results.on_grid([r for r in recs if r["robot"] == robot], dict(mass_scale=ms, length_scale=ls), cell)
    paths.append(out / f"grid_c_walks_{robot}.png")
    plots.grid_heatmap(table, "c", ms, ls, paths[-1], f"fraction walking {duration:g} s in C MuJoCo",
                       f"{robot}: of the {'done ' if done else ''}learners per cell (blank: none)", vmin=0, vmax=1)
  return paths


def _num(v) -> str:
  return "–" if v is None else f"{v:.2g}"


def _pct(f):
  return "–" if f is None else f"{f:.1%}"


def plot(rec_m, rec_c, i, label, path, diverge_t, window, z=1):
  """`z`: the hip height's qpos index (`controller.Z`, `controller3d.Z`)."""
  fig = plots._figure(9, 7)
  ax = fig.subplots(3, 1, sharex=True)
  for rec, name, style in ((rec_m, "MJX float32", "-"), (rec_c, "C MuJoCo float64", "--")):
    t, q, v, alive = (np.asarray(getattr(rec, f))[i] for f in ("time", "qpos", "qvel", "alive"))
    keep = alive & (t <= window)
    ax[0].plot(t[keep], q[keep, z], style, label=name)
    ax[1].plot(t[keep], v[keep, 0], style, label=name)
    st = [(a, b) for a, b in strides(rec, i) if a <= window]
    if st:
      ax[2].step([a for a, _ in st], [b for _, b in st], style, where="post", label=name)
  for a in ax:
    if diverge_t is not None and diverge_t <= window:
      a.axvline(diverge_t, color="grey", lw=0.8)
    a.grid(alpha=0.3)
  ax[0].set_ylabel("hip height (m)")
  ax[1].set_ylabel("hip speed (m/s)")
  ax[2].set_ylabel("action per stride")
  ax[2].set_xlabel("time (s)")
  ax[0].legend(loc="lower right")
  return plots._save(fig, path, label)


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--checkpoint", required=True, help="a training run's DIR/checkpoints")
  ap.add_argument("--learners", default="all", help="all, or learner indices i,j,...")
  ap.add_argument("--duration", type=float, default=100.0, help="seconds to walk")
  ap.add_argument("--plot-learner", type=int, default=None,
                  help="learner whose gait is drawn (default: the first whose C and MJX walks differ most)")
  ap.add_argument("--plot-seconds", type=float, default=10.0, help="seconds of the walk drawn")
  ap.add_argument("--out", required=True, help="output directory")
  ap.add_argument("--overwrite", action="store_true", help="replace an earlier study in --out")
  args = ap.parse_args(argv)
  try:
    if not args.duration > 0:
      raise ValueError(f"--duration must be positive, got {args.duration}")
    saved = replay.load(args.checkpoint)
    learners = replay.parse_learners(args.learners, len(saved.who))
    if args.plot_learner is not None and args.plot_learner not in learners:
      raise ValueError(f"--plot-learner {args.plot_learner} is not among --learners")
    out = cli.prepare_out(args.out, ["study.json"], args.overwrite)
  except (ValueError, checkpoint.CheckpointError) as e:
    sys.exit(f"frozen_replay_study.py: error: {e}")
  insts = replay.instances(saved, learners, [{}])
  dt = saved.cfg.timestep
  walls, runs = {}, {}
  for name, engine, step, every in (("mjx", "mjx", dt, RECORD_EVERY), ("c", "c", dt, RECORD_EVERY),
                                    ("mjx_half_dt", "mjx", dt / 2, 0)):
    t0 = time.perf_counter()
    runs[name] = replay.evaluate(saved, learners, insts, args.duration, every, engine, step)
    walls[name] = time.perf_counter() - t0
    n_ok = sum(not r["fell"] for r in runs[name][0])
    print(f"{name:12s} dt {step:g} s: {n_ok}/{len(learners)} walk {args.duration:g} s ({walls[name]:.0f} s wall)",
          flush=True)
  rec_m, rec_c = runs["mjx"][1], runs["c"][1]
  run_dir = pathlib.Path(args.checkpoint).resolve().parent
  trained = {}  # the run's own counts, from training
  if (run_dir / "summary.json").is_file():
    trained = {r["learner"]: r for r in json.loads((run_dir / "summary.json").read_text()) if r["learner"] in learners}
  labels = condition_labels(saved.who, learners)
  rows = []
  for i, k in enumerate(learners):
    sm, sc = strides(rec_m, i), strides(rec_c, i)
    j = first_difference(sm, sc)
    row = dict(learner=k, seed=saved.who.seeds[k], condition=labels[i],
               walked_s={e: runs[e][0][i]["walked_s"] for e in ENGINES},
               walks={e: not runs[e][0][i]["fell"] for e in ENGINES},
               strides=dict(mjx=len(sm), c=len(sc)), first_different_stride=None if j is None else j + 1)  # 1: the first
    if "trials_to_frozen" in trained.get(k, {}):  # under the frozen target
      row["done"] = trained[k]["trials_to_frozen"] is not None
    if j is not None:
      row.update(first_difference_time_s=dict(mjx=sm[j][0] if j < len(sm) else None, c=sc[j][0] if j < len(sc) else None),
                 actions_there=dict(mjx=sm[j][1] if j < len(sm) else None, c=sc[j][1] if j < len(sc) else None))
    rows.append(row)
  overall = tally(rows)
  walks = overall["walks_fraction"]
  same = float(np.mean([r["walks"]["mjx"] == r["walks"]["c"] for r in rows]))
  diffs = [r["first_different_stride"] for r in rows if r["first_different_stride"] is not None]
  summary = dict(duration_s=args.duration, timestep_s=dt, **overall, same_outcome_c_vs_mjx=same,
                 learners_with_different_actions=len(diffs),
                 first_different_stride_median=float(np.median(diffs)) if diffs else None)
  if trained:
    recs = [trained[k] for k in learners]
    summary["paper_success_fraction"] = float(np.mean([r["success"] for r in recs]))
    if "trials_to_frozen" in recs[0]:  # under the frozen target
      ttt = [(r["trials_to_target"], r["trials_to_frozen"]) for r in recs]
      extra = [f - t for t, f in ttt if f is not None]
      summary.update(frozen_target_success_fraction=float(np.mean([f is not None for _, f in ttt])),
                     first_success_policy_walks_fraction=float(np.mean([f == t for t, f in ttt if t is not None])),
                     extra_trials_mean=float(np.mean(extra)) if extra else None,
                     extra_trials_median=float(np.median(extra)) if extra else None)
  summary["by_condition"] = by_condition(rows)
  k_plot = args.plot_learner
  if k_plot is None:  # the first learner that walks in one engine and falls in the other, else 0
    k_plot = next((r["learner"] for r in rows if r["walks"]["mjx"] != r["walks"]["c"]), learners[0])
  i = learners.index(k_plot)
  d_t = rows[i].get("first_difference_time_s", {}).get("c")
  plot(rec_m, rec_c, i, f"learner {k_plot} (seed {saved.who.seeds[k_plot]}), greedy, learning off, dt {dt:g} s",
       out / "gait.png", d_t, args.plot_seconds, z=2 if insts[0].dims == 3 else 1)
  maps = grid_maps(saved.who, rows, args.duration, out)
  dev = jax.devices()[0]
  result = dict(command="python " + " ".join(sys.argv), checkpoint=str(args.checkpoint), step=saved.step,
                date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                device=f"{dev.platform} ({dev.device_kind})", versions=checkpoint.versions(), wall_s=walls,
                summary=summary, plotted_learner=k_plot, figures=[p.name for p in [out / "gait.png", *maps]],
                learners=rows)
  results.write_json(out / "study.json", result)
  lines = [f"| engine | dt (s) | walk {args.duration:g} s |", "|---|---|---|",
           f"| MJX float32 | {dt:g} | {walks['mjx']:.1%} |", f"| C MuJoCo float64 | {dt:g} | {walks['c']:.1%} |",
           f"| MJX float32 | {dt / 2:g} | {walks['mjx_half_dt']:.1%} |", "",
           f"{len(learners)} learners of {args.checkpoint} (step {saved.step}); same outcome C vs MJX: {same:.1%}; "
           f"learners whose C and MJX actions differ within the walk: {len(diffs)}"
           + (f" (the first differing stride: number {summary['first_different_stride_median']:g} at the median, "
              f"1 being the first)" if diffs else "")]
  if "paper_success_fraction" in summary:
    lines.append(f"reached the target in training (paper's count): {summary['paper_success_fraction']:.1%}")
  if "frozen_target_success_fraction" in summary:
    lines.append(f"done under the frozen target: {summary['frozen_target_success_fraction']:.1%}; policy right after "
                 f"the first success walks: {summary['first_success_policy_walks_fraction']:.1%}; extra trials over "
                 f"the paper's count: mean {_num(summary['extra_trials_mean'])}, median {_num(summary['extra_trials_median'])}")
  if "done" in summary:
    lines.append("of the done, walk: " + ", ".join(f"{e} {_pct(summary['done_walks_fraction'][e])}" for e in ENGINES))
  if summary["by_condition"]:
    done = "done" in summary
    lines += ["", "| condition | learners | MJX | C MuJoCo | MJX dt/2 |" + (" done | of the done: MJX | C | dt/2 |" if done else ""),
              "|---" * (9 if done else 5) + "|"]
    for c in summary["by_condition"]:
      lines.append(f"| {c['condition']} | {c['learners']} | " + " | ".join(_pct(c["walks_fraction"][e]) for e in ENGINES)
                   + (f" | {c['done']} | " + " | ".join(_pct(c["done_walks_fraction"][e]) for e in ENGINES) if done else "")
                   + " |")
  (out / "table.md").write_text("\n".join(lines) + "\n")
  print("\n".join(lines))
  print(f"results in {out}")


if __name__ == "__main__":
  main()
