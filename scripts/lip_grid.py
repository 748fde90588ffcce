"""Can the walking core walk at a swing time at all? A grid of hand-written S1 policies.

Each policy is the LIP foot placement of `mjxbiped.policies` with its own (a, b) and target
speed, plus a separate x_f for the first stride from feet-together (where the LIP prediction
from standing is poor). Every policy walks one instance, all in one batch; the JSON records,
per swing time, how many walked the whole duration and the best ten.

  python scripts/lip_grid.py --swing-time 0.4,0.45,0.5 --initial-speed 0 --duration 20 \
      --out results/explorations/lip_grid_swing_time.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import pathlib
import sys
from importlib import metadata

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import policies, rollout, walk

FIRST_XF = (0.03, 0.04, 0.05, 0.06)  # m: x_f of the first stride
A = (0.15, 0.20, 0.25, 0.30, 0.35)
B = (0.1, 0.2, 0.3, 0.5)
TARGET = (0.3, 0.4, 0.5, 0.6)  # m/s: the speed the policy steers to (the ankle's stays 0.7)


def policy(p, obs):
  lip, first_xf = p
  first = (jnp.abs(obs.x_ha) < 1e-3) & (jnp.abs(obs.step) < 1e-3)  # feet together: the start
  return jnp.where(first, first_xf, policies.lip_foot_placement(lip, obs))


def run(swing_time: float, initial_speed: float, duration: float):
  grid = list(itertools.product(FIRST_XF, A, B, TARGET))
  inst = [walk.Instance(swing_time=swing_time, initial_speed=initial_speed) for _ in grid]
  env, dt = walk.build_batch(inst)
  lip = jax.vmap(policies.lip_params)(env.geom, env.gains, env.task, jnp.asarray([(a, b) for _, a, b, _ in grid], jnp.float32))
  lip = lip._replace(desired_speed=jnp.asarray([t for *_, t in grid], jnp.float32))
  params = (lip, jnp.asarray([f for f, *_ in grid], jnp.float32))
  fn = rollout.simulate(ctl.FOOT_X, policy, int(round(duration / dt)), 0)
  sim, _ = fn(env, params)
  m = rollout.summarize(jax.device_get(sim.metrics), dt)
  best = np.argsort(-m["walked_s"], kind="stable")[:10]
  return dict(swing_time=swing_time, policies=len(grid),
              walked_full=int((~m["fell"]).sum()),
              best=[dict(first_xf=grid[k][0], a=grid[k][1], b=grid[k][2], target_speed=grid[k][3],
                         walked_s=round(float(m["walked_s"][k]), 3),
                         mean_speed_mps=round(float(m["mean_speed_mps"][k]), 3)) for k in best])


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--swing-time", default="0.4,0.45,0.5")
  ap.add_argument("--initial-speed", type=float, default=0.0)
  ap.add_argument("--duration", type=float, default=20.0)
  ap.add_argument("--out", required=True)
  args = ap.parse_args()
  out = pathlib.Path(args.out)
  if out.exists():
    sys.exit(f"{out} exists; remove it first")
  rows = [run(float(t), args.initial_speed, args.duration) for t in args.swing_time.split(",")]
  for r in rows:
    print(f"T_s {r['swing_time']}: {r['walked_full']}/{r['policies']} walked {args.duration} s; "
          f"best {r['best'][0]['walked_s']} s")
  out.write_text(json.dumps(dict(
      what="S1 hand-written policies (LIP foot placement, own first stride) per swing time, SF",
      command="python " + " ".join(sys.argv), initial_speed=args.initial_speed, duration_s=args.duration,
      device=str(jax.devices()[0].platform), batch=len(FIRST_XF) * len(A) * len(B) * len(TARGET),
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx")},
      grid=dict(first_xf=FIRST_XF, a=A, b=B, target_speed=TARGET),
      results=rows), indent=1))


if __name__ == "__main__":
  main()
