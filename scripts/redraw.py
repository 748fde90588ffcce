"""Redraws a train.py run's learning curves and, for a mass × length grid, its heatmaps from the
files the run wrote (config.json, summary.json, stats.json, learning_curves.csv), with the
current figure code: nothing trains or walks. Fig. 6's stride sequences need the learners'
stride logs, which no file keeps: they stay as drawn.

  python scripts/redraw.py results/paper/robustness_grid
"""

from __future__ import annotations

import argparse
import csv
import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))  # train.py, beside scripts/
import train  # noqa: E402
from mjxbiped import cli, learn, plots, results  # noqa: E402


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("run", type=pathlib.Path, help="a train.py output folder")
  run = ap.parse_args(argv).run
  config = json.loads((run / "config.json").read_text())
  cfg = learn.Config.from_dict(config["learn"])
  summary = json.loads((run / "summary.json").read_text())
  conditions = json.loads((run / "stats.json").read_text())["conditions"]
  curve = np.full((len(summary), cfg.max_trials), np.nan)
  with results.open_csv(run / "learning_curves.csv") as f:
    for row in csv.DictReader(f):
      curve[int(row["learner"]), int(row["trial"]) - 1] = float(row["walked_s"])
  plots.learning_curves({label: curve[c["learners"]] for label, c in conditions.items()}, run / "learning_curves.png",
                        cfg.target_s, cfg.max_trials, title=f"{config['preset']}: {cfg.implementation}")
  names = ("robot", "mass_scale", "length_scale")
  swept = cli.swept_values(argparse.Namespace(**{n: str(config["options"][n]) for n in names}))
  if len(swept["mass_scale"]) > 1 and len(swept["length_scale"]) > 1:
    train.grid_plots(run, summary, swept, cfg)
  print(f"figures of {run} redrawn")


if __name__ == "__main__":
  main()
