"""Can a swing-time law walk a robot at all? Linear laws in S2's setting (step length fixed).

Each law is T_s = clip(a + b (ẋ⁺ − ẋ_d) + c x_ha⁺ + d (l_step⁺ − L), lo, hi) on S2's stride
state (`--lateral`: + e ẏ⁺ + f y_ha⁺, a 3D robot's frontal stride state too), one walker
each, all in one batch, from the standing start under S2's failure bounds (a 3D robot's
frontal bounds beside them, `--frontal-bounds` to widen them). `--around a,b,c,d` perturbs one
law instead of drawing laws at random; `--cem G` then searches G generations of the
cross-entropy method from it (the best 16 of each batch set the next one's mean and spread).
`--descent-ramp` replaces a 3D robot's ramp of the swing foot's descent. The JSON records how
many walked the whole duration, their failure causes and the best ten laws (per generation).

  python scripts/swing_time_laws.py --robot m2,m2_3d --laws 256 --duration 20 --out runs/laws.json
  python scripts/swing_time_laws.py --robot m2,m2_3d --laws 128 --around 0.27,-0.43,1.69,1.43 --out runs/around.json
  python scripts/swing_time_laws.py --robot m2_3d --laws 128 --around 0.27,-0.43,1.69,1.43 --cem 6 --clip 0.26,0.4 --out runs/cem.json
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import checkpoint, controller3d, learn, rollout, walk
from mjxbiped import controller as ctl

RANDOM = ((0.2, 0.6), (-1.5, 1.5), (-3.0, 3.0), (-2.0, 2.0))  # ranges of a, b, c, d
LATERAL = ((-1.0, 1.0), (-3.0, 3.0))  # of e, f with --lateral
AROUND_SIGMA = (0.03, 0.3, 0.5, 0.5)
CEM_SIGMA, CEM_FLOOR, CEM_ELITE = (0.04, 0.5, 1.0, 1.0), (0.005, 0.05, 0.1, 0.1), 16


def laws(n: int, around, lateral: bool):
  if around is None:
    rng = np.random.default_rng(0)
    p = np.stack([rng.uniform(lo, hi, n) for lo, hi in RANDOM], 1)
    return np.concatenate([p, np.stack([rng.uniform(lo, hi, n) for lo, hi in LATERAL], 1)], 1) if lateral else p
  rng = np.random.default_rng(1)
  return np.concatenate([[around], around + rng.normal(0, 1, (n - 1, 4)) * AROUND_SIGMA])


def walker(robot: str, n: int, step_length: float, duration: float, clip, descent_ramp):
  """laws (n, 4 or 6) → per-law metrics (`rollout.summarize`), one compiled batch walk."""
  inst = [walk.Instance(robot=robot, step_length=step_length) for _ in range(n)]
  env, dt = walk.build_batch(inst, bounds=learn.IMPLEMENTATIONS["s2"].bounds)
  if descent_ramp is not None:
    env = env._replace(gains=env.gains._replace(descent_ramp=jnp.full_like(env.gains.descent_ramp, descent_ramp)))
  v_d = inst[0].desired_speed

  def law(q, o):
    t = q[0] + q[1] * (o.speed - v_d) + q[2] * o.x_ha + q[3] * (o.step - step_length)
    if len(q) == 6:  # the frontal stride state too (a 3D robot's)
      t = t + q[4] * o.lateral_speed + q[5] * o.lateral_offset
    return jnp.clip(t, *clip)
  fn = rollout.simulate(ctl.SWING_TIME, law, int(round(duration / dt)))
  return lambda p: rollout.summarize(jax.device_get(fn(env, jnp.asarray(p, jnp.float32))[0].metrics), dt)


def tally(p, m, duration):
  w = m["walked_s"]
  best = np.argsort(-w, kind="stable")[:10]
  return dict(walked_whole=int((w >= duration - 1e-6).sum()), walked_5s=int((w >= 5).sum()), longest_s=float(w.max()),
              first_law_walked_s=float(w[0]), causes=dict(collections.Counter(map(str, m["cause"]))),
              best=[dict(law=[round(float(v), 4) for v in p[k]], walked_s=float(w[k]), steps=int(m["steps"][k]),
                         mean_speed_mps=float(m["mean_speed_mps"][k]), cause=str(m["cause"][k])) for k in best])


def cem(run, around, n: int, gens: int, duration: float):
  """Generations of the cross-entropy method from `around`; their tallies."""
  rng, mu, sd, out = np.random.default_rng(2), np.asarray(around, float), np.asarray(CEM_SIGMA), []
  for g in range(gens):
    p = mu + rng.normal(0, 1, (n, 4)) * sd
    m = run(p)
    elite = np.argsort(-m["walked_s"], kind="stable")[:CEM_ELITE]
    out.append(dict(generation=g, mean=mu.round(4).tolist(), sigma=sd.round(4).tolist(), **tally(p, m, duration)))
    print(f"generation {g}: walk {duration:g} s {out[-1]['walked_whole']}/{n}, longest {out[-1]['longest_s']:.1f} s", flush=True)
    mu, sd = p[elite].mean(0), np.maximum(p[elite].std(0), CEM_FLOOR)
  return out


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--robot", default="m2,m2_3d")
  ap.add_argument("--laws", type=int, default=256)
  ap.add_argument("--around", default=None, metavar="A,B,C,D")
  ap.add_argument("--cem", type=int, default=0, metavar="G", help="with --around: G generations of the cross-entropy method")
  ap.add_argument("--step-length", type=float, default=0.3)
  ap.add_argument("--duration", type=float, default=20.0)
  ap.add_argument("--clip", default="0.2,1.0", metavar="LO,HI", help="the swing times a law may give (s)")
  ap.add_argument("--frontal-bounds", default=None, metavar="ROLL,LATERAL_SPEED",
                  help=f"a 3D robot's frontal failure bounds (default {controller3d.FRONTAL_BOUNDS})")
  ap.add_argument("--descent-ramp", type=float, default=None, metavar="S",
                  help="a 3D robot's ramp of the swing foot's descent (s; default the robot's)")
  ap.add_argument("--lateral", action="store_true",
                  help="random laws with e ẏ⁺ + f (hip − stance ankle along y) added (3D robots only)")
  ap.add_argument("--out", required=True)
  args = ap.parse_args(argv)
  out = pathlib.Path(args.out)
  if out.exists():
    raise SystemExit(f"--out {out} exists; nothing is overwritten")
  around = None if args.around is None else np.asarray([float(v) for v in args.around.split(",")])
  if around is not None and around.shape != (4,):
    raise SystemExit("--around: four numbers a,b,c,d")
  if args.cem and around is None:
    raise SystemExit("--cem: searches from a law; give it with --around")
  robots = args.robot.split(",")
  planar = any(walk.Instance(robot=r).dims == 2 for r in robots)
  if args.lateral and (around is not None or planar):
    raise SystemExit("--lateral: random laws on 3D robots only")
  if args.descent_ramp is not None and planar:
    raise SystemExit("--descent-ramp: a 3D robot's gain; the planar robots descend at once")
  clip = tuple(float(v) for v in args.clip.split(","))
  if args.frontal_bounds:  # read by walk.make_bounds when the batch is built
    controller3d.FRONTAL_BOUNDS = tuple(float(v) for v in args.frontal_bounds.split(","))
  res = {}
  for r in robots:
    run = walker(r, args.laws, args.step_length, args.duration, clip, args.descent_ramp)
    if args.cem:
      res[r] = dict(generations=cem(run, around, args.laws, args.cem, args.duration))
      continue
    p = laws(args.laws, around, args.lateral)
    res[r] = v = tally(p, run(p), args.duration)
    print(f"{r:16s} walk {args.duration:g} s: {v['walked_whole']}/{len(p)}; 5 s: {v['walked_5s']}; longest "
          f"{v['longest_s']:.1f} s; first law {v['first_law_walked_s']:.1f} s; {v['causes']}")
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(dict(command="python scripts/swing_time_laws.py " + " ".join(sys.argv[1:] if argv is None else argv),
                                 versions=checkpoint.versions(), device=str(jax.devices()[0]), laws=args.laws,
                                 around=args.around, clip=clip, frontal_bounds=controller3d.FRONTAL_BOUNDS,
                                 descent_ramp=args.descent_ramp, results=res), indent=1))


if __name__ == "__main__":
  main()
