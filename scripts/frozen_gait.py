"""Adds the closing frozen walk to a run made before train.py walked it, from the run's
checkpoint: every final greedy policy walks its target once with learning off, as train.py's
end does, and summary.json gains frozen_walked_s, frozen_success, gait_period and
gait_speed_swing_mps per learner, stats.json the frozen fraction and the gait tally per
condition and, under run.frozen_walk, this command, device and date (the report states them).

  python scripts/frozen_gait.py results/paper/s1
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

from mjxbiped import checkpoint, replay, results, stats


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("run", type=pathlib.Path, help="a train.py folder with summary.json, stats.json and checkpoints/")
  args = ap.parse_args(argv)
  try:
    summary = json.loads((args.run / "summary.json").read_text())
    info = json.loads((args.run / "stats.json").read_text())
    saved = replay.load(args.run / "checkpoints")
    if saved.cfg.impl.commanded:
      raise ValueError("a commanded run's frozen walk takes each learner's training schedule, which the checkpoint's "
                       "agents do not hold")
    if len(saved.who) != len(summary):
      raise ValueError(f"the checkpoint holds {len(saved.who)} learners, summary.json {len(summary)}")
    if any("frozen_walked_s" in r for r in summary):
      raise ValueError("summary.json has the frozen walk already")
  except (OSError, ValueError, checkpoint.CheckpointError) as e:
    sys.exit(f"frozen_gait.py: error: {e}")
  t0 = time.perf_counter()
  frozen = replay.frozen(saved.cfg, saved.who, saved.agents)
  for k, rec in enumerate(summary):
    rec.update(frozen_walked_s=float(frozen.walked_s[k]), frozen_success=bool(frozen.walks[k]),
               gait_period=frozen.gait_period[k], gait_speed_swing_mps=frozen.gait_speed_swing_mps[k])
  for label, c in info["conditions"].items():
    recs = [summary[k] for k in c["learners"]]
    c.update(frozen_success=float(np.mean([r["frozen_success"] for r in recs])), gait=stats.gait_tally(recs))
    print(f"{label}: frozen policy walks {saved.cfg.target_s:g} s: {c['frozen_success']:.0%}; {stats.gait_line(c['gait'])}")
  dev = jax.devices()[0]
  info["run"]["frozen_walk"] = dict(
      command="python " + " ".join(sys.argv), checkpoint_step=saved.step, device=f"{dev.platform} ({dev.device_kind})",
      versions=checkpoint.versions(), date=datetime.date.today().isoformat(), wall_s=time.perf_counter() - t0)
  results.write_json(args.run / "summary.json", summary)
  results.write_json(args.run / "stats.json", info)
  print(f"summary.json and stats.json of {args.run} updated")


if __name__ == "__main__":
  main()
