"""Checks the fast solver settings (assets/scene.xml) against C MuJoCo at default settings.

For each robot, the same walking controller (LIP heuristic, T_s 0.3 s, ankle control on) runs
100 s on: MJX with the fast options, C MuJoCo with the fast options, and C MuJoCo with the
default solver (Newton 100 / line search 50, eulerdamp on). Pass: all walk the full duration,
mean speeds within 0.05 m/s and mean hip heights within 0.01 m of the default-settings run.

  python bench/solver_check.py [--duration 100] [--out bench/results/solver_check.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import platform
import sys
from importlib import metadata

from mjxbiped import reference, walk


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--duration", type=float, default=100.0)
  ap.add_argument("--robots", default="spring_flamingo,m2")
  ap.add_argument("--out", default="bench/results/solver_check.json")
  ap.add_argument("--overwrite", action="store_true")
  args = ap.parse_args()
  out = pathlib.Path(args.out)
  if out.exists() and not args.overwrite:
    sys.exit(f"{out} exists; pass --overwrite to replace it")

  rows, ok = [], True
  for robot in args.robots.split(","):
    inst = walk.Instance(robot=robot)
    mjx_rec = walk.run_heuristic([inst], args.duration, record_every=0)[0][0]
    mjx_rec.update(engine="mjx", solver="fast")
    fast, wall_fast = reference.walk_c(inst, args.duration, "fast")
    default, wall_default = reference.walk_c(inst, args.duration, "default")
    fast["wall_s"], default["wall_s"] = wall_fast, wall_default
    for r in (mjx_rec, fast, default):
      r = {k: (float(v) if hasattr(v, "dtype") and v.dtype.kind == "f" else v) for k, v in r.items()}
      dv = r["mean_speed_mps"] - default["mean_speed_mps"]
      dz = r["mean_hip_height_m"] - default["mean_hip_height_m"]
      r.update(d_speed_vs_default=dv, d_height_vs_default=dz,
               passes=(not r["fell"]) and abs(dv) <= 0.05 and abs(dz) <= 0.01)
      ok &= r["passes"]
      rows.append(r)
      print(f"{robot:16s} {r['engine']:4s} {r['solver']:8s} fell={r['fell']!s:5s} walked={r['walked_s']:6.1f}s "
            f"v={r['mean_speed_mps']:.3f} z={r['mean_hip_height_m']:.4f} dv={dv:+.4f} dz={dz:+.4f}")

  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(dict(
      check="fast solver vs C MuJoCo default settings, same controller", passes=bool(ok),
      tolerance=dict(speed_mps=0.05, hip_height_m=0.01), duration_s=args.duration,
      command=" ".join(["python"] + sys.argv), date=datetime.datetime.now(datetime.UTC).isoformat(),
      device=f"CPU ({platform.processor() or platform.machine()})",
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx")},
      runs=rows), indent=1, default=float))
  print("PASS" if ok else "FAIL", "->", out)
  sys.exit(0 if ok else 1)


if __name__ == "__main__":
  main()
