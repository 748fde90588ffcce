"""A sweep's wall time: the 1024-learner `s1_swing_sweep` run to completion, setting against setting.

Each setting (`--settings NAME=OPTIONS;...`, run one after another, alone) is
`python train.py --preset s1_swing_sweep --num-seeds N --first-seed S OPTIONS` in a fresh
process. Per setting it records the process wall (start-up and compile included), the
compile time on the critical path, the wall of the main batch and of the CPU tail, the
slowest learner's simulated time, physics steps per second, and the preset's results per
swing time (reached within 90 trials, median and 90th percentile trials, censored at the
limit + 1), so that a faster setting is seen to keep them.

  python bench/sweep_wall.py --first-seed 50000 --out bench/results/sweep_wall_h100.json \
      --settings "previous=--timestep 0.002 --tail-devices 0" "current="
"""

from __future__ import annotations

import argparse
import csv
import collections
import datetime
import json
import os
import pathlib
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from importlib import metadata

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent


def slowest(curves: pathlib.Path) -> list[float]:
  """Simulated seconds per learner (its trials' lengths summed), slowest first."""
  t = collections.defaultdict(float)
  with open(curves) as f:
    for r in csv.DictReader(f):
      t[int(r["learner"])] += float(r["walked_s"])
  return sorted(t.values(), reverse=True)


def run_one(name: str, options: str, num_seeds: int, first_seed: int, work: pathlib.Path) -> dict:
  out = work / name
  cmd = [sys.executable, "train.py", "--preset", "s1_swing_sweep", "--num-seeds", str(num_seeds),
         "--first-seed", str(first_seed), "--out", str(out), *shlex.split(options)]
  print("$", " ".join(cmd[1:]), flush=True)
  t0 = time.perf_counter()
  proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
  wall = time.perf_counter() - t0
  if proc.returncode:
    raise SystemExit(f"sweep_wall.py: {name} failed:\n{proc.stderr[-3000:]}")
  stats = json.loads((out / "stats.json").read_text())
  info = stats["run"]
  sim = slowest(out / "learning_curves.csv")
  res = dict(name=name, options=options, command=" ".join(["python"] + cmd[1:]), process_wall_s=wall,
             compile_s=info["compile_s"], learning_wall_s=info["wall_s"], phases=info["phases"],
             tail=info["tail"], shrunk=info["shrunk"], dt=info["dt"], chunks=info["chunks"],
             total_physics_steps=info["total_physics_steps"],
             steps_per_s=info["total_physics_steps"] / info["wall_s"], stopped_early=info["stopped_early"],
             slowest_learner_sim_s=sim[:3], median_learner_sim_s=float(np.median(sim)),
             conditions={label: {k: c[k] for k in ("n", "success", "within_90", "median", "p90", "mean_speed_mps") if k in c}
                         for label, c in stats["conditions"].items()})
  print(f"  {name}: {wall:.1f} s process wall, compile {res['compile_s']:.1f} s, main {info['phases']['main']['wall_s']:.1f} s, "
        f"tail {info['phases']['tail']['wall_s']:.1f} s; slowest learner {sim[0]:.0f} simulated s", flush=True)
  for label, c in res["conditions"].items():
    print(f"    {label}: {c}", flush=True)
  return res


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--settings", nargs="+", required=True, metavar="NAME=OPTIONS",
                  help="train.py options per setting, e.g. 'previous=--timestep 0.002 --tail-devices 0'")
  ap.add_argument("--num-seeds", type=int, default=256, help="seeds per swing time (256: 1024 learners)")
  ap.add_argument("--first-seed", type=int, default=50000)
  ap.add_argument("--out", required=True, help="JSON file (rewritten after each setting)")
  ap.add_argument("--runs-dir", default=None, help="keep each setting's run folder here (default: a temporary one)")
  ap.add_argument("--overwrite", action="store_true")
  args = ap.parse_args()
  out = pathlib.Path(args.out)
  if out.exists() and not args.overwrite:
    sys.exit(f"{out} exists; pass --overwrite to replace it, or another --out")
  settings = []
  for s in args.settings:
    name, eq, opts = s.partition("=")
    if not eq or not name.isidentifier():
      sys.exit(f"sweep_wall.py: error: --settings takes NAME=OPTIONS, got {s!r}")
    settings.append((name, opts))
  import jax  # only to name the device: the runs are separate processes
  dev = jax.devices()[0]
  rows = []
  out.parent.mkdir(parents=True, exist_ok=True)
  with tempfile.TemporaryDirectory() as tmp:
    work = pathlib.Path(args.runs_dir or tmp)
    for name, opts in settings:
      rows.append(run_one(name, opts, args.num_seeds, args.first_seed, work))
      out.write_text(json.dumps(dict(
          what="1024-learner s1_swing_sweep to completion, one process per setting, run one after another",
          command="python " + " ".join(shlex.quote(a) for a in sys.argv),
          date=datetime.datetime.now(datetime.UTC).isoformat(),
          device=dict(kind=dev.device_kind, platform=dev.platform, host=platform.platform(), cpus=os.cpu_count()),
          versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax")},
          seeds=[args.first_seed, args.first_seed + args.num_seeds - 1], runs=rows), indent=1))
  print("->", out)


if __name__ == "__main__":
  main()
