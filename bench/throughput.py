"""Physics steps per second of our loops against raw `mjx.step`, same model, options and batch.

  raw:   jit(vmap(scan(mjx.step))) from the standing start, replaying the torques the walk
         applied (recorded beforehand), so raw steps through the very states the walk visits.
  walk:  controller + state machine + mjx.step + failure checks + metrics under the LIP
         heuristic (`rollout.simulate`), S1 action, of each --robot (Spring Flamingo; m2_3d:
         M2 in 3D, its frontal plane placed by the LIP formula).
  learn: the whole training loop (`learn.batch_fns`): the above with the CMAC Q-learner
         choosing and updating every stride, trials restarting on failure.

Per batch: compile (lower + compile + first call) timed apart, then the best of --repeats
calls of --steps steps, kinds alternating so a change of host load hits all. Writes a JSON
with device, versions, options and command; refuses to overwrite without --overwrite.

  python bench/throughput.py --batch 1,64,256 --steps 200             # CPU
  python bench/throughput.py --batch 1024,4096,16384,65536 --steps 500  # GPU
  python bench/throughput.py --cpu-devices 16 --batch 1,4,16,64 --kinds learn  # a CPU tail
  python bench/throughput.py --robot spring_flamingo,m2_3d --batch 1024,16384  # planar beside 3D

With --cpu-devices N the batch is split over the first min(batch, N) of N JAX CPU devices,
as a run's tail splits its last learners over the host's cores.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import time
from importlib import metadata

import jax
import jax.numpy as jnp

from mjxbiped import controller as ctl  # first: silences MJX's lines about warp
from mjxbiped import learn, policies, rollout, sharding, walk
from mujoco import mjx
from mjxbiped.robots import model_axes

KINDS = ("raw", "walk", "learn")


def jobs(batch: int, n_steps: int, kinds, args=None, cfg: learn.Config = learn.Config(), robot="spring_flamingo"):
  """name → (jitted function, its arguments) for `batch` default instances of `robot` (or the
  heuristic's batch inputs `args`; `cfg`: the learner of the "learn" kind)."""
  if args is None:
    args, _ = walk.heuristic_inputs([walk.Instance(robot=robot)] * batch)
  env, _ = args
  out = {}
  if "raw" in kinds:
    def tape(env, pp):  # the walk's torques, step by step: (batch, n_steps, 6)
      def one(env, pp):
        def body(sim, _):
          sim, _, _ = rollout.sim_step(ctl.FOOT_X, policies.lip_foot_placement, env, pp, sim)
          return sim, sim.data.ctrl
        sim = rollout.init(env)
        return sim.data, jax.lax.scan(body, sim, None, length=n_steps)[1]
      return jax.vmap(one, in_axes=(rollout.env_axes(env), 0))(env, pp)

    def raw(m, d, ctrl):
      one = lambda m, d, c: jax.lax.scan(lambda d, u: (mjx.step(m, d.replace(ctrl=u)), None), d, c)[0]
      return jax.vmap(one, in_axes=(model_axes(m), 0, 0))(m, d, ctrl)
    d0, ctrl = jax.jit(tape)(*args)
    out["raw"] = (jax.jit(raw), (env.model, d0, ctrl))
  if "walk" in kinds:
    out["walk"] = (rollout.simulate(ctl.FOOT_X, policies.lip_foot_placement, n_steps), args)
  if "learn" in kinds:
    init, advance = learn.batch_fns(cfg, n_steps, donate=False)
    keys = jax.random.split(jax.random.key(0), batch)
    env = env._replace(bounds=walk.make_bounds(walk.Instance(robot=robot).dims, cfg.impl.bounds, batch))
    out["learn"] = (advance, (env, init(env, keys)))
  return out


def measure(fns: dict, batch: int, n_steps: int, repeats: int, inspect=None) -> dict:
  """Compile time and the best of `repeats` calls per job; `inspect(compiled)` adds fields."""
  res = {}
  for name, (fn, args) in fns.items():
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    jax.block_until_ready(compiled(*args))
    mem = compiled.memory_analysis()
    res[name] = dict(compile_s=time.perf_counter() - t0, times_s=[], fn=compiled,
                     bytes_per_instance=None if mem is None else
                     (mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes) / batch,
                     **(inspect(compiled) if inspect else {}))
  for _ in range(repeats):
    for name, (_, args) in fns.items():
      t0 = time.perf_counter()
      jax.block_until_ready(res[name]["fn"](*args))
      res[name]["times_s"].append(time.perf_counter() - t0)
  for r in res.values():
    del r["fn"]
    r["steps_per_s"] = batch * n_steps / min(r["times_s"])
  return res


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--batch", default="1,64,256", help="comma list of batch sizes")
  ap.add_argument("--steps", type=int, default=500, help="physics steps per timed call")
  ap.add_argument("--repeats", type=int, default=3)
  ap.add_argument("--kinds", default=",".join(KINDS), help=f"comma list of {', '.join(KINDS)}")
  ap.add_argument("--out", default=None, help="JSON file (default bench/results/throughput_<platform>.json)")
  ap.add_argument("--cpu-devices", type=int, default=0, help="split each batch over this many CPU devices")
  ap.add_argument("--robot", default="spring_flamingo", help="comma list of robots, each measured at every batch")
  ap.add_argument("--overwrite", action="store_true")
  args = ap.parse_args()
  if args.cpu_devices:
    jax.config.update("jax_platforms", "cpu")
    jax.config.update("jax_num_cpu_devices", args.cpu_devices)
  batches = sorted({int(b) for b in args.batch.split(",")})
  kinds = args.kinds.split(",")
  if any(k not in KINDS for k in kinds) or any(b < 1 for b in batches) or args.steps < 1:
    sys.exit(f"bad --kinds/--batch/--steps: kinds from {KINDS}, positive batches and steps")
  dev = jax.devices()[0]
  out = pathlib.Path(args.out or f"bench/results/throughput_{dev.platform}.json")
  if out.exists() and not args.overwrite:
    sys.exit(f"{out} exists; pass --overwrite to replace it, or --out")

  robot_names = args.robot.split(",")
  for r in robot_names:
    walk.Instance(robot=r).validate()
  rows = []
  print(f"device {dev.device_kind} ({dev.platform}); {args.steps} steps a call, best of {args.repeats}")
  for b, robot in ((b, r) for b in batches for r in robot_names):
    fns = jobs(b, args.steps, kinds, robot=robot)
    if args.cpu_devices:
      mesh = sharding.cpu_mesh(min(b, args.cpu_devices))
      fns = {k: (fn, sharding.put(a, mesh)) for k, (fn, a) in fns.items()}
    res = measure(fns, b, args.steps, args.repeats)
    row = dict(batch=b, robot=robot, devices=min(b, args.cpu_devices) if args.cpu_devices else 1, **res)
    for k in ("walk", "learn"):
      if k in res and "raw" in res:
        row[f"{k}_over_raw"] = res[k]["steps_per_s"] / res["raw"]["steps_per_s"]
    rows.append(row)
    print(f"{robot:15s} B={b:6d} " + "  ".join(f"{k} {r['steps_per_s']:10.4g}/s (compile {r['compile_s']:.0f} s)"
                                    for k, r in res.items())
          + "".join(f"  {k}/raw {row[f'{k}_over_raw']:.2f}" for k in ("walk", "learn") if f"{k}_over_raw" in row),
          flush=True)

  m = walk.build_batch([walk.Instance()])[0].model
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(dict(
      what="physics steps/s: raw mjx.step vs walk (controller+physics) vs learn (whole training loop)",
      command="python " + " ".join(sys.argv), date=datetime.datetime.now(datetime.UTC).isoformat(),
      device=dict(kind=dev.device_kind, platform=dev.platform, count=jax.device_count(),
                  host=platform.platform(), cpus=os.cpu_count(), loadavg=os.getloadavg()),
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax")},
      options=dict(timestep=float(m.opt.timestep[0]), iterations=int(m.opt.iterations),
                   ls_iterations=int(m.opt.ls_iterations), eulerdamp="disabled"),
      steps=args.steps, repeats=args.repeats, results=rows), indent=1))
  print("->", out)


if __name__ == "__main__":
  main()
