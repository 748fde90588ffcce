"""Compares trials-to-target of two training runs: a one-sided Mann–Whitney U test (run A
slower than run B, censored at limit + 1) and a plot of both learning curves.

  python scripts/compare_runs.py results/paper/s1_limp results/paper/s1 --out /tmp/ankle
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import sys

import numpy as np

from mjxbiped import plots, results, stats


def load(run: pathlib.Path):
  summary = json.loads((run / "summary.json").read_text())
  limit = summary[0]["max_trials"]
  curves = np.full((len(summary), limit), np.nan)
  with results.open_csv(run / "learning_curves.csv") as f:
    for row in csv.DictReader(f):
      curves[int(row["learner"]), int(row["trial"]) - 1] = float(row["walked_s"])
  return summary, limit, curves


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("slower", type=pathlib.Path, help="run expected to need more trials")
  ap.add_argument("faster", type=pathlib.Path)
  ap.add_argument("--out", type=pathlib.Path, required=True, help="output directory")
  args = ap.parse_args()
  (a, limit_a, ca), (b, limit_b, cb) = load(args.slower), load(args.faster)
  if limit_a != limit_b:
    sys.exit(f"trial limits differ ({limit_a} vs {limit_b}): censoring would not be comparable")
  ttt = lambda s: [r["trials_to_target"] for r in s]
  res = stats.slower(ttt(a), ttt(b), limit_a)
  # A learner stopped by a wall-time limit before its trial limit is censored earlier than the
  # rest; say how far each got, so a reader can check that it does not change the ranking.
  not_done = lambda s: [r["trials_run"] for r in s
                        if not r.get("done", r["success"] or r["trials_run"] >= r["max_trials"])]
  res.update(slower=str(args.slower), faster=str(args.faster),
             describe_slower=stats.describe(ttt(a), limit_a), describe_faster=stats.describe(ttt(b), limit_b),
             slower_stopped_early_trials_run=not_done(a), faster_stopped_early_trials_run=not_done(b),
             faster_max_trials_to_target=max([t for t in ttt(b) if t] or [None]))
  args.out.mkdir(parents=True, exist_ok=True)
  (args.out / "comparison.json").write_text(json.dumps(res, indent=1))
  plots.learning_curves({args.slower.name: ca, args.faster.name: cb}, args.out / "learning_curves.png", 100.0,
                        limit_a, title=f"{args.slower.name} vs {args.faster.name}: one-sided MWU p = {res['p']:.2g}")
  print(json.dumps(res, indent=1))


if __name__ == "__main__":
  main()
