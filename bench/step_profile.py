"""Where a physics step's time goes: per-step latency and kernels per step, by pipeline stage.

For each batch size and each set of solver options (`--variants`), three loops of
`--steps` steps from the standing start of the swing sweep's learners (Spring Flamingo,
T_s 0.2–0.5 from standstill, the `s1_swing_sweep` CMAC):

  raw:   jit(vmap(scan(mjx.step))) replaying the torques a walk applied (recorded first);
  walk:  controller + state machine + mjx.step + failure checks under the LIP heuristic;
  learn: the whole training loop (`learn.batch_fns`), the CMAC Q-learner acting and learning.

Kernels per step are counted in the compiled program: the instructions of the chunk loop's
body that launch work (fusions, custom calls, copies, ...; not parameters, tuples or
bitcasts), nested loops times their trip count. Each is attributed to the innermost named
scope it was traced under (MJX's `fwd_position`, `solve`, ...; ours `controller`,
`learner`, ...). On a GPU a step of a small batch costs about its kernel count times the
launch latency, so the counts say where cutting pays.

  python bench/step_profile.py --batch 64,1024 --variants baseline,ls2,nowarm --out bench/results/step_profile_h100.json
"""

from __future__ import annotations

import argparse
import collections
import datetime
import json
import os
import pathlib
import platform
import re
import sys
from importlib import metadata

import jax

import throughput  # bench/throughput.py: the same loops, timed the same way (imports mjxbiped first)
from mjxbiped import learn, walk
from mujoco import mjx
from mujoco.mjx._src.types import DisableBit

# Scopes a kernel is attributed to, innermost first: the first that its op name contains.
SCOPES = ("solve", "fwd_position", "fwd_velocity", "fwd_actuation", "fwd_acceleration", "euler",
          "controller", "failure", "metrics", "learner", "restart", "step")
# Solver options tried (on top of assets/scene.xml's): name → (ls_iterations, extra disable flags).
VARIANTS = {
    "baseline": (None, ()),
    "ls2": (2, ()),
    "ls1": (1, ()),
    "nowarm": (None, ("WARMSTART",)),
    "ls2_nowarm": (2, ("WARMSTART",)),
}
# The swing sweep's learner (preset s1_swing_sweep).
SWEEP_CFG = learn.Config(implementation="s1", max_trials=150,
                         cmac=learn.CmacLayout(width=(0.25, 0.05, 1.0), n_tilings=32, action_tile=9))
NOT_KERNELS = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all",
               "opt-barrier", "partition-id", "replica-id", "while", "conditional", "call"}


def _computations(text: str) -> dict[str, list[str]]:
  comps, name = {}, None
  for line in text.splitlines():
    head = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
    if head and not line.startswith(" "):
      name = head.group(1)
      comps[name] = []
      if line.startswith("ENTRY"):
        comps["__entry__"] = comps[name]
    elif name and line.startswith("  "):
      comps[name].append(line)
  return comps


def _opcode(line: str) -> str:
  rhs = line.split("=", 1)[1] if "=" in line else line
  m = re.search(r"\s([a-z][a-z0-9\-_.]*)\(", rhs)
  return m.group(1) if m else ""


def _scope(line: str) -> str:
  m = re.search(r'op_name="([^"]*)"', line)
  path = m.group(1) if m else ""
  for s in SCOPES:
    if f"/{s}/" in f"/{path}/" or path.endswith(f"/{s}"):
      return s
  return "other"


def kernel_counts(text: str, n_steps: int) -> tuple[int, dict[str, int]]:
  """(kernels per step, per scope) of the loop that runs `n_steps` steps in compiled HLO `text`."""
  comps = _computations(text)

  def trip(line):
    m = re.search(r'"known_trip_count":\{"n":"(\d+)"', line)
    return int(m.group(1)) if m else 1

  def count(name, mult, out):
    for line in comps.get(name, ()):
      op = _opcode(line)
      if op == "while":
        body = re.search(r"body=%?([\w.\-]+)", line).group(1)
        cond = re.search(r"condition=%?([\w.\-]+)", line).group(1)
        count(body, mult * trip(line), out)
        count(cond, mult * trip(line), out)
      elif op == "conditional":
        for b in re.findall(r"%([\w.\-]+)", line.split("branch_computations=", 1)[-1].split("}", 1)[0]):
          count(b, mult, out)
        out["conditional"] += mult
      elif op == "call":
        count(re.search(r"to_apply=%?([\w.\-]+)", line).group(1), mult, out)
      elif op and op not in NOT_KERNELS:
        out[_scope(line)] += mult

  loops = [l for l in comps["__entry__"] if _opcode(l) == "while" and trip(l) == n_steps]
  if not loops:
    raise RuntimeError(f"no loop of {n_steps} trips in the compiled program")
  out = collections.Counter()
  body = re.search(r"body=%?([\w.\-]+)", loops[0]).group(1)
  count(body, 1, out)
  return sum(out.values()), dict(out.most_common())


def with_options(model: mjx.Model, variant: str) -> mjx.Model:
  """`model` with a `VARIANTS` entry's solver options."""
  ls, flags = VARIANTS[variant]
  opt = model.opt
  if ls is not None:
    opt = opt.replace(ls_iterations=ls)
  for f in flags:
    opt = opt.replace(disableflags=opt.disableflags | getattr(DisableBit, f))
  return model.replace(opt=opt)


def jobs(batch: int, n_steps: int, kinds, variant: str):
  """name → (jitted function, arguments) for `batch` learners of the swing sweep."""
  per = max(1, batch // 4)
  insts = [walk.Instance(swing_time=t, initial_speed=0.0) for t in (0.2, 0.3, 0.4, 0.5) for _ in range(per)][:batch]
  insts += [insts[-1]] * (batch - len(insts))
  (env, pp), _ = walk.heuristic_inputs(insts)
  return throughput.jobs(batch, n_steps, kinds, (env._replace(model=with_options(env.model, variant)), pp), SWEEP_CFG)


def measure(fns: dict, batch: int, n_steps: int, repeats: int) -> dict:
  def kernels(compiled):
    n, by_scope = kernel_counts(compiled.as_text(), n_steps)
    return dict(kernels_per_step=n, kernels_by_scope=by_scope)
  res = throughput.measure(fns, batch, n_steps, repeats, inspect=kernels)
  for r in res.values():
    r["ms_per_step"] = 1e3 * min(r["times_s"]) / n_steps
    r["us_per_kernel"] = 1e3 * r["ms_per_step"] / max(r["kernels_per_step"], 1)
  return res


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--batch", default="64,1024", help="comma list of batch sizes")
  ap.add_argument("--steps", type=int, default=500, help="physics steps per timed call")
  ap.add_argument("--repeats", type=int, default=3)
  ap.add_argument("--kinds", default="raw,walk,learn", help="comma list of raw, walk, learn")
  ap.add_argument("--variants", default="baseline", help=f"comma list of {', '.join(VARIANTS)}")
  ap.add_argument("--out", required=True, help="JSON file")
  ap.add_argument("--overwrite", action="store_true")
  args = ap.parse_args()
  batches = sorted({int(b) for b in args.batch.split(",")})
  kinds, variants = args.kinds.split(","), args.variants.split(",")
  bad = [k for k in kinds if k not in ("raw", "walk", "learn")] + [v for v in variants if v not in VARIANTS]
  if bad or any(b < 1 for b in batches) or args.steps < 1:
    sys.exit(f"step_profile.py: error: unknown kinds/variants {bad}, or a non-positive batch or step count")
  out = pathlib.Path(args.out)
  if out.exists() and not args.overwrite:
    sys.exit(f"{out} exists; pass --overwrite to replace it, or another --out")
  dev = jax.devices()[0]
  print(f"device {dev.device_kind} ({dev.platform}); {args.steps} steps a call, best of {args.repeats}", flush=True)
  rows = []
  for b in batches:
    for v in variants:
      res = measure(jobs(b, args.steps, kinds, v), b, args.steps, args.repeats)
      rows.append(dict(batch=b, variant=v, options=dict(ls_iterations=VARIANTS[v][0], disable=list(VARIANTS[v][1])), **res))
      for k, r in res.items():
        top = ", ".join(f"{s} {n}" for s, n in list(r["kernels_by_scope"].items())[:6])
        print(f"B={b:5d} {v:10s} {k:5s} {r['ms_per_step']:.4f} ms/step {r['steps_per_s']:10.4g} steps/s "
              f"{r['kernels_per_step']:4d} kernels ({top})", flush=True)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(dict(
      what="per-step latency and kernels per step of raw mjx.step / walk / learn, by solver options",
      command="python " + " ".join(sys.argv), date=datetime.datetime.now(datetime.UTC).isoformat(),
      device=dict(kind=dev.device_kind, platform=dev.platform, count=jax.device_count(),
                  host=platform.platform(), cpus=os.cpu_count()),
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax")},
      steps=args.steps, repeats=args.repeats, results=rows), indent=1))
  print("->", out)


if __name__ == "__main__":
  main()
