"""Is S3's myopic reward a signal a greedy learner can walk by? A brute-force oracle.

At every stride start the oracle runs all 41 swing times of Table IV from the current state
(one batch) and keeps the one whose eq. 7 reward −K_r |ẋ′ − ẋ_d| is best, a failure counting
worst; no learning, no function approximation. `--timing` says which ẋ′ rewards the action:
`next` (the COM passing the ankle of the foot the action placed, in the next stride: the
learner's) or `own` (the crossing in the action's own stride, over the previous action's
foot: an earlier learner's). The JSON records the walk and the actions chosen.

  python scripts/myopic_oracle.py --timing next,own --duration 20 --out results/explorations/s3_myopic_oracle.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from importlib import metadata

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import learn, rollout, walk

HORIZON_S = 1.6  # long enough for two strides at the longest swing that does not fall first


def run(timing: str, duration: float, ankle_gain: float):
  impl = learn.IMPLEMENTATIONS["s3"]
  ts = np.asarray(impl.actions, np.float32)
  n = len(ts)
  inst = walk.Instance(robot="m2", step_length=0.25, ankle_gain=ankle_gain)
  env, dt = walk.build_batch([inst] * n, bounds=impl.bounds)  # n identical copies: one per branch
  horizon = int(round(HORIZON_S / dt))

  def one(env, p, sim):
    sim, ev, fell = rollout.sim_step(ctl.SWING_TIME, lambda p, obs: p, env, p, sim)
    return sim, (ev.stride_start, ev.vpcom_speed, fell)

  def branch(env, p, sim):
    return jax.lax.scan(lambda s, _: one(env, p, s), sim, None, length=horizon)[1]

  def advance(env, p, sim, steps):
    return jax.lax.fori_loop(0, steps, lambda _, s: one(env, p, s)[0], sim)

  axes = (rollout.env_axes(env), 0, 0)
  branch = jax.jit(jax.vmap(branch, in_axes=axes))
  advance = jax.jit(jax.vmap(advance, in_axes=axes + (None,)))
  sim = jax.jit(jax.vmap(rollout.init, in_axes=(rollout.env_axes(env),)))(env)
  later = 2 if timing == "next" else 1  # which later stride start reports the rewarded ẋ′
  chosen, t, alive = [], 0.0, True
  while alive and t < duration:
    starts, vpcom, fell = jax.device_get(branch(env, jnp.asarray(ts), sim))
    score, next_start = np.empty(n), np.empty(n, int)
    for a in range(n):
      s = np.flatnonzero(starts[a, 1:]) + 1
      f = np.flatnonzero(fell[a])
      first_fall = f[0] if len(f) else horizon
      next_start[a] = s[0] if len(s) else horizon
      measured = len(s) >= later and first_fall > s[later - 1]
      # Eq. 7's reward where ẋ′ is reached alive; a failure ranks below, later falls higher.
      score[a] = -impl.k_r * abs(vpcom[a, s[later - 1]] - inst.desired_speed) if measured else -10 + first_fall / horizon
    a = int(np.argmax(score))
    chosen.append(dict(t=round(t, 3), swing_time=round(float(ts[a]), 3), reward=round(float(score[a]), 4)))
    sim = advance(env, jnp.full(n, ts[a]), sim, int(next_start[a]))
    alive, t = bool(jax.device_get(sim.metrics.alive)[0]), float(jax.device_get(sim.data.time)[0])
  walked = float(jax.device_get(sim.metrics.walked)[0]) * dt
  return dict(timing=timing, ankle_gain=ankle_gain, walked_s=round(walked, 3), fell=not alive,
              strides=len(chosen), swing_times_used=sorted({c["swing_time"] for c in chosen}),
              worst_reward=min(c["reward"] for c in chosen), first_strides=chosen[:12])


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--timing", default="next,own")
  ap.add_argument("--duration", type=float, default=20.0)
  ap.add_argument("--ankle-gain", type=float, default=walk.Instance.ankle_gain)
  ap.add_argument("--out", required=True)
  args = ap.parse_args()
  out = pathlib.Path(args.out)
  if out.exists():
    sys.exit(f"{out} exists; remove it first")
  timings = args.timing.split(",")
  if bad := [t for t in timings if t not in ("next", "own")]:
    sys.exit(f"--timing: unknown {bad}; known: next, own")
  rows = [run(t, args.duration, args.ankle_gain) for t in timings]
  for r in rows:
    print(f"timing {r['timing']}: walked {r['walked_s']} s ({'fell' if r['fell'] else 'alive'}), "
          f"{r['strides']} strides, swing times {r['swing_times_used']}")
  out.write_text(json.dumps(dict(
      what="S3 (M2, Table IV) under a brute-force myopic oracle: per stride the best of all 41 swing times by eq. 7",
      command="python " + " ".join(sys.argv), duration_s=args.duration, device=str(jax.devices()[0].platform),
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx")}, results=rows), indent=1))


if __name__ == "__main__":
  main()
