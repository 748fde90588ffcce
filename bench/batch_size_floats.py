"""Do a learner's floats depend on the batch it runs in? The swing sweep's 64 T_s-0.2 learners
run alone (64), beside the T_s-0.3 ones (128) and in the whole sweep (256), a short run each
with no shrinking; their last trials' float metrics are compared. Writes a JSON record.

  python bench/batch_size_floats.py --out bench/results/batch_size_floats_cpu.json
"""

import argparse
import datetime
import json
import platform
import sys
from importlib import metadata

import jax
import numpy as np

from mjxbiped import experiment, learn, walk


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--out", required=True)
  args = ap.parse_args()
  cfg = learn.Config(implementation="s1", max_trials=6, target_s=3.0,
                     cmac=learn.CmacLayout(width=(0.25, 0.05, 1.0), action_tile=6, n_tilings=32))
  conds = [walk.Instance(swing_time=t, initial_speed=0.0) for t in (0.2, 0.3, 0.4, 0.5)]
  runs = {n: experiment.run(cfg, experiment.Learners.grid(conds[:n // 64], 64), chunk_s=1.0, min_batch=10**9)[0]
          for n in (64, 128, 256)}
  again = experiment.run(cfg, experiment.Learners.grid(conds, 64), chunk_s=1.0, min_batch=10**9)[0]
  rows = []
  for n, ln in [*runs.items(), ("256 again", again)]:
    row = dict(batch=n)
    for f in ("x_last", "step_sum", "hip_z_time"):
      a, b = np.asarray(getattr(ln.last, f))[:64], np.asarray(getattr(runs[256].last, f))[:64]
      row[f] = dict(equal=bool(np.array_equal(a, b)), max_abs_diff=float(np.max(np.abs(a - b))))
    row["curves_equal"] = bool(np.array_equal(np.asarray(ln.curve)[:64], np.asarray(runs[256].curve)[:64], equal_nan=True))
    rows.append(row)
  rec = dict(what="the 64 T_s-0.2 learners' last-trial floats in batches of 64, 128 and 256 (and 256 again), "
                  "against the batch of 256; no shrinking", command="python " + " ".join(sys.argv),
             date=datetime.datetime.now(datetime.timezone.utc).isoformat(),
             device=dict(platform=jax.default_backend(), kind=jax.devices()[0].device_kind, host=platform.platform()),
             versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx")}, results=rows)
  with open(args.out, "w") as f:
    json.dump(rec, f, indent=1)
  for r in rows:
    print(r)


if __name__ == "__main__":
  main()
