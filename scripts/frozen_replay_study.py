"""Do the saved learners' greedy policies walk outside the trajectory they learned on?

Each learner of a checkpoint walks from its standing start with learning off, for --duration
seconds: on MJX (float32) at the run's time step, on C MuJoCo at the same step (controller,
state machine and CMAC lookup in float64, `reference.walk_batch`) and on MJX at half the step.
Per learner: the time walked in each, and where C and MJX first choose different actions
(stride, time, the two actions). Writes DIR/study.json, DIR/table.md and DIR/gait.png (one
learner's hip height, hip speed and actions in both engines, overlaid).

  python scripts/frozen_replay_study.py --checkpoint tests/fixtures/s1_b20_run/checkpoints \\
      --out results/frozen_replay/s1_cpu
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
import time

import jax
import numpy as np

from mjxbiped import checkpoint, cli, replay, results

RECORD_EVERY = 10  # physics steps per sample: a hand-over (0.03 s) spans at least one sample
HANDOVER, SINGLE = (7, 8), (5, 6)  # the paper's state numbers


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


def plot(rec_m, rec_c, i, label, path, diverge_t, window):
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
  for rec, name, style in ((rec_m, "MJX float32", "-"), (rec_c, "C MuJoCo float64", "--")):
    t, q, v, alive = (np.asarray(getattr(rec, f))[i] for f in ("time", "qpos", "qvel", "alive"))
    keep = alive & (t <= window)
    ax[0].plot(t[keep], q[keep, 1], style, label=name)
    ax[1].plot(t[keep], v[keep, 0], style, label=name)
    st = [(a, b) for a, b in strides(rec, i) if a <= window]
    if st:
      ax[2].step([a for a, _ in st], [b for _, b in st], style, where="post", label=name)
  for a in ax:
    if diverge_t is not None and diverge_t <= window:
      a.axvline(diverge_t, color="grey", lw=0.8)
  ax[0].set_ylabel("hip height (m)")
  ax[1].set_ylabel("hip speed (m/s)")
  ax[2].set_ylabel("action per stride")
  ax[2].set_xlabel("time (s)")
  ax[0].legend(loc="lower right")
  ax[0].set_title(label)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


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
  (rm, rec_m), (rc, rec_c), (rh, _) = runs["mjx"], runs["c"], runs["mjx_half_dt"]
  rows = []
  for i, k in enumerate(learners):
    sm, sc = strides(rec_m, i), strides(rec_c, i)
    j = first_difference(sm, sc)
    row = dict(learner=k, seed=saved.who.seeds[k], walked_s=dict(mjx=rm[i]["walked_s"], c=rc[i]["walked_s"],
                                                                 mjx_half_dt=rh[i]["walked_s"]),
               strides=dict(mjx=len(sm), c=len(sc)), first_different_stride=None if j is None else j + 1)  # 1: the first
    if j is not None:
      row.update(first_difference_time_s=dict(mjx=sm[j][0] if j < len(sm) else None, c=sc[j][0] if j < len(sc) else None),
                 actions_there=dict(mjx=sm[j][1] if j < len(sm) else None, c=sc[j][1] if j < len(sc) else None))
    rows.append(row)
  walks = {e: float(np.mean([not r["fell"] for r in runs[e][0]])) for e in runs}
  same = float(np.mean([rm[i]["fell"] == rc[i]["fell"] for i in range(len(learners))]))
  diffs = [r["first_different_stride"] for r in rows if r["first_different_stride"] is not None]
  summary = dict(learners=len(learners), duration_s=args.duration, timestep_s=dt, walks_fraction=walks,
                 same_outcome_c_vs_mjx=same, learners_with_different_actions=len(diffs),
                 first_different_stride_median=float(np.median(diffs)) if diffs else None)
  run_dir = pathlib.Path(args.checkpoint).resolve().parent
  if (run_dir / "summary.json").is_file():  # the run's own counts, from training
    recs = [r for r in json.loads((run_dir / "summary.json").read_text()) if r["learner"] in learners]
    summary["paper_success_fraction"] = float(np.mean([r["success"] for r in recs]))
    if "trials_to_frozen" in recs[0]:  # under the frozen target
      ttt = [(r["trials_to_target"], r["trials_to_frozen"]) for r in recs]
      extra = [f - t for t, f in ttt if f is not None]
      summary.update(frozen_target_success_fraction=float(np.mean([f is not None for _, f in ttt])),
                     first_success_policy_walks_fraction=float(np.mean([f == t for t, f in ttt if t is not None])),
                     extra_trials_mean=float(np.mean(extra)) if extra else None,
                     extra_trials_median=float(np.median(extra)) if extra else None)
  k_plot = args.plot_learner
  if k_plot is None:  # the first learner that walks in one engine and falls in the other, else 0
    k_plot = next((r["learner"] for r in rows if (r["walked_s"]["mjx"] >= args.duration) != (r["walked_s"]["c"] >= args.duration)),
                  learners[0])
  i = learners.index(k_plot)
  d_t = rows[i].get("first_difference_time_s", {}).get("c")
  plot(rec_m, rec_c, i, f"learner {k_plot} (seed {saved.who.seeds[k_plot]}), greedy, learning off, dt {dt:g} s",
       out / "gait.png", d_t, args.plot_seconds)
  dev = jax.devices()[0]
  result = dict(command="python " + " ".join(sys.argv), checkpoint=str(args.checkpoint), step=saved.step,
                date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                device=f"{dev.platform} ({dev.device_kind})", versions=checkpoint.versions(), wall_s=walls,
                summary=summary, plotted_learner=k_plot, learners=rows)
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
                 f"the paper's count: mean {summary['extra_trials_mean']}, median {summary['extra_trials_median']}")
  (out / "table.md").write_text("\n".join(lines) + "\n")
  print("\n".join(lines))
  print(f"results in {out}")


if __name__ == "__main__":
  main()
