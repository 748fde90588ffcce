"""Replays a swing policy on a batch of robot variants and writes metrics and plots.

  python eval.py --policy heuristic --robot spring_flamingo --duration 100 --out runs/sf
  python eval.py --policy heuristic --robot m2 --mass-scale 0.8:1.2:8 --length-scale 0.9:1.1:8 --out runs/m2_grid

Swept options take a value `v`, a list `a,b,c` or a range `LO:HI:N`; several form their
Cartesian product, and every instance runs in one jitted call. Writes DIR/metrics.json (one
record per instance), a stick diagram and time series of one instance (--plot-instance).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from mjxbiped import cli, plots, reference, walk

STICK_WINDOW = 2.0  # s: the stick diagram shows the last seconds of the walk (the steady gait)
SERIES_WINDOW = 10.0  # s: a close-up of the start, besides the whole walk


def parse_args(argv=None):
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--policy", choices=["heuristic"], default="heuristic",
                  help="heuristic: the LIP foot-placement baseline (S1 action)")
  ap.add_argument("--duration", type=float, default=100.0, help="seconds to walk")
  ap.add_argument("--engine", choices=["mjx", "c"], default="mjx",
                  help="mjx: one batched call; c: C MuJoCo, one instance after another (reference)")
  ap.add_argument("--out", required=True, help="output directory")
  ap.add_argument("--overwrite", action="store_true", help="replace an existing DIR/metrics.json")
  ap.add_argument("--plot-instance", type=int, default=0, help="instance whose gait is plotted")
  cli.add_swept_args(ap, ("robot", "mass_scale", "length_scale", "swing_time", "initial_speed", "ankle_control"))
  return ap.parse_args(argv)


def main(argv=None):
  args = parse_args(argv)
  try:
    instances, swept = cli.instances_from_args(args)
    if not 0 <= args.plot_instance < len(instances):
      raise ValueError(f"--plot-instance must lie in [0, {len(instances) - 1}], got {args.plot_instance}")
    if not args.duration > 0:
      raise ValueError(f"--duration must be positive, got {args.duration}")
    out = cli.prepare_out(args.out, ["metrics.json"], args.overwrite)
  except ValueError as e:
    sys.exit(f"eval.py: error: {e}")

  print(f"{len(instances)} instance(s) ({', '.join(f'{k}×{len(v)}' for k, v in swept.items())}), "
        f"{args.duration:g} s each, engine {args.engine}", flush=True)
  t0 = time.perf_counter()
  if args.engine == "mjx":
    records, series = walk.run_heuristic(instances, args.duration)
  else:
    records = [reference.walk_c(inst, args.duration)[0] for inst in instances]
    series = None
  wall = time.perf_counter() - t0
  (out / "metrics.json").write_text(json.dumps(records, indent=1, default=cli.json_default))
  n_ok = sum(not r["fell"] for r in records)
  print(f"walked the full {args.duration:g} s: {n_ok}/{len(records)} in {wall:.1f} s wall")
  for r in records[:16]:
    print(cli.format_metrics(r))
  if len(records) > 16:
    print(f"... {len(records) - 16} more in {out / 'metrics.json'}")
  if series is not None:
    k = args.plot_instance
    inst = instances[k]
    one = cli.take(series, k)
    g = cli.geometry_of(inst)
    end = float(one.time[-1])
    t0, t1 = max(0.0, end - STICK_WINDOW), end
    stick = cli.window(one, t0, t1)
    plots.stick_diagram(g, stick.qpos, stick.time, out / "stick_diagram.png", alive=stick.alive,
                        title=f"{inst.robot}, instance {k}, {t0:.0f}–{t1:.0f} s")
    for name, (a, b) in (("time_series_start", (0.0, SERIES_WINDOW)), ("time_series", (0.0, end))):
      plots.time_series(cli.window(one, a, b), out / f"{name}.png", desired_speed=inst.desired_speed,
                        desired_hip_height=float(g.hip_height), param_label="u: x_ha^f (m)",
                        title=f"{inst.robot}, instance {k}: heuristic policy, {a:.0f}–{min(b, end):.0f} s")
    print(f"plots of instance {k} in {out}")

if __name__ == "__main__":
  main()
