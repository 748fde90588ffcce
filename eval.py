"""Replays swing policies on batches of robot variants and writes metrics and plots.

  python eval.py --policy heuristic --robot spring_flamingo --duration 100 --out runs/sf
  python eval.py --policy heuristic --robot m2 --mass-scale 0.8:1.2:8 --length-scale 0.9:1.1:8 --out runs/m2_grid
  python eval.py --checkpoint runs/s1/checkpoints --learners 0,1 --duration 100 --out runs/s1_eval
  python eval.py --checkpoint runs/s1/checkpoints --grid mass_scale=0.7:1.3:7 length_scale=0.85:1.15:7 \
      --duration 30 --out runs/s1_robust
  python eval.py --checkpoint runs/s3_speed/checkpoints --speed-schedule slow_fast 0:0.5,10:0.9,20:0.6 \
      --compare runs/s3_m2/checkpoints --out runs/s3_speed_tracking

Swept options take a value `v`, a list `a,b,c` or a range `LO:HI:N`; several form their
Cartesian product, and every instance runs in one jitted call. With --checkpoint, the saved
learners' greedy policies walk their own task on each variant (--robot, --mass-scale,
--length-scale or --grid; default: their own robot), on MJX or (--engine c) C MuJoCo with the
controller and CMAC lookup in float64, at the run's time step or --timestep. An option that
does not apply to the mode given is refused. Writes DIR/metrics.json and
metrics.csv (one record per instance), a stick diagram and time series of one instance
(a note instead when it fell before its first recorded sample), robustness tables and
heatmaps for a mass × length grid, and with --video an MP4. A variant that falls never stops
the batch: its metrics are written like any other's. With --speed-schedule, the learners (and
those of --compare, and the LIP heuristic) walk each schedule of ẋ_d instead, on MJX or C MuJoCo
(--engine): DIR/strides.csv, tracking.json and tracking.png (mjxbiped/tracking.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import jax
import numpy as np

from mjxbiped import kinematics3d as k3
from mjxbiped import (checkpoint, cli, plots, policies, reference, replay, results, robots, rollout, speed, stats, terrain,
                      tracking, walk)
from mjxbiped import controller as ctl

STICK_WINDOW = 2.0  # s: the stick diagram shows the last seconds of the walk (the steady gait)
SERIES_WINDOW = 10.0  # s: a close-up of the start, besides the whole walk


def parse_args(argv=None):
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--policy", choices=["heuristic"], default=None,
                  help="heuristic (default without --checkpoint): the LIP foot-placement baseline (S1 action)")
  ap.add_argument("--checkpoint", default=None, help="a training run's DIR/checkpoints: replay its learners")
  ap.add_argument("--step", type=int, default=None, help="checkpoint step (default: the latest)")
  ap.add_argument("--learners", default=None, help="all (default), or learner indices i,j,... of the checkpoint")
  ap.add_argument("--grid", nargs="+", default=None, metavar="NAME=VALUES",
                  help="robustness grid, e.g. mass_scale=0.7:1.3:7 length_scale=0.85:1.15:7")
  ap.add_argument("--video", default=None, metavar="FILE.mp4",
                  help="render the plotted instance's walk: an MP4, or a GIF if FILE ends in .gif")
  ap.add_argument("--video-seconds", type=float, default=None,
                  help="seconds of the walk the video shows, from the start (default 10)")
  ap.add_argument("--duration", type=float, default=None,
                  help="seconds to walk (default 100; with --speed-schedule, the longest schedule's length)")
  ap.add_argument("--speed-schedule", nargs="+", default=None, metavar="SCHEDULE",
                  help="with --checkpoint: walk under each schedule of the desired speed: T:V,T:V,... "
                       f"(s, m/s), a file of such pairs, or one of {', '.join(speed.NAMED)}")
  ap.add_argument("--compare", nargs="+", default=None, metavar="CHECKPOINT",
                  help="with --speed-schedule: other runs' checkpoints walking the same schedules")
  ap.add_argument("--settle-strides", type=int, default=None,
                  help="with --speed-schedule: strides after each change left out of the RMS error "
                       f"(default {speed.SETTLE_STRIDES})")
  ap.add_argument("--engine", choices=["mjx", "c"], default=None,
                  help="mjx (default): one batched call; c: C MuJoCo (reference): saved learners side by side with "
                       "controller and CMAC in float64, the heuristic one instance after another (side by side "
                       "with --speed-schedule)")
  ap.add_argument("--timestep", type=float, default=None,
                  help="physics time step in s (default: the scene's 0.002, or with --checkpoint the run's)")
  ap.add_argument("--out", required=True, help="output directory")
  ap.add_argument("--overwrite", action="store_true", help="replace an existing DIR/metrics.json")
  ap.add_argument("--plot-instance", type=int, default=None, help="instance whose gait is plotted (default 0)")
  cli.add_swept_args(ap, EVAL_SWEPT)
  return ap.parse_args(argv)


# train.py's swept options but the step length and the desired speed.
EVAL_SWEPT = tuple(n for n in cli.SWEPT if n not in ("step_length", "desired_speed"))
VARIANT = ("robot", "mass_scale", "length_scale", "hip_spacing_scale", "gain_law", *walk.PERTURB_DEFAULTS)  # what --checkpoint may vary; the task is the run's


PLOTS = ("stick_diagram.png", "time_series_start.png", "time_series.png")  # of the plotted instance
FRONTAL = "frontal_start.png"  # a 3D robot's frontal plane, over the start
GIF_FPS = 12.5  # frames a second of a --video GIF: small enough to show in a README


def plot_walk(one, inst, out, param_label, what, k):
  """Stick diagram of the last seconds walked (up to the end, or to the fall), time series of
  the start and of the whole walk; returns the names of the files written. An instance that
  fell before its first recorded sample leaves nothing to draw: a one-line note instead (and
  no plots of an earlier run left in `out`)."""
  g = cli.geometry_of(inst)
  alive = np.asarray(one.alive, bool)
  if not alive.all():  # the series ends at the fall: a fallen walk can diverge and restart (time from 0)
    one = jax.tree.map(lambda x: np.asarray(x)[:int(np.argmin(alive)) + 1], one)
  frontal = []
  if inst.dims == 3:  # the frontal plane's figure, and the paper's of the sagittal plane from its projection
    ts = np.asarray(one.time, np.float64)
    if not np.asarray(one.alive, bool)[:1].all():
      (out / FRONTAL).unlink(missing_ok=True)
    else:
      frontal = [plots.frontal_series(g, cli.window(one, 0.0, SERIES_WINDOW), out / FRONTAL,
                                      title=f"{inst.robot}, {what}, frontal plane, 0–{min(SERIES_WINDOW, ts[-1]):.0f} s").name]
    one = one._replace(**dict(zip(("qpos", "qvel"), map(np.asarray, jax.vmap(k3.sagittal)(one.qpos, one.qvel)))))
  ts, alive = np.asarray(one.time, np.float64), np.asarray(one.alive, bool)
  n_alive = len(ts) if alive.all() else int(np.argmin(alive))  # alive is monotone
  if n_alive == 0:
    for name in PLOTS:
      (out / name).unlink(missing_ok=True)
    when = f"within {ts[0]:.3g} s, before its first recorded sample" if len(ts) else "with no sample recorded"
    print(f"eval.py: note: instance {k} fell {when}; no stick diagram or time series to draw")
    return []
  end = float(ts[n_alive - 1])
  t0, t1 = max(0.0, end - STICK_WINDOW), end
  stick = cli.window(one, t0, t1)
  span = f"{t0:.1f}–{t1:.1f} s, before the fall" if n_alive < len(ts) else f"{t0:.0f}–{t1:.0f} s"
  ground = terrain.of_one(inst)
  written = [plots.stick_diagram(g, stick.qpos, stick.time, out / PLOTS[0], alive=stick.alive,
                                 title=f"{inst.robot}, {what}, {span}",
                                 ground=None if ground is None else ground.heights)]
  end = float(ts[-1])
  for name, (a, b) in ((PLOTS[1], (0.0, SERIES_WINDOW)), (PLOTS[2], (0.0, end))):
    written.append(plots.time_series(cli.window(one, a, b), out / name, desired_speed=inst.desired_speed,
                                     desired_hip_height=float(g.hip_height), param_label=param_label,
                                     title=f"{inst.robot}, {what}, {a:.0f}–{min(b, end):.0f} s"))
  return [p.name for p in written] + frontal


def write_video(one, inst, path, seconds):
  from mjxbiped import video  # GL is touched only when a video is asked for
  try:
    ground = terrain.of_one(inst)  # the walk's planks around the hip in every frame
    model = robots.build_model(robots.get_robot(*inst.variant), ground=ground is not None)
    dt = float(one.time[1] - one.time[0])
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)  # only reached when it was refused or --overwrite given
    qpos = np.asarray(cli.window(one, 0.0, seconds).qpos)
    if path.suffix.lower() == ".gif":  # a README's size: at most GIF_FPS frames a second
      every = max(1, int(np.ceil(1.0 / (GIF_FPS * dt))))
      video.render_gif(model, qpos[::every], path, fps=1.0 / (every * dt), ground=ground)
    else:
      video.render_video(model, qpos, path, fps=1.0 / dt, ground=ground)
    print(f"video in {path}")
  except video.VideoUnavailable as e:
    print(f"eval.py: no video: {e}")


def write_records(out, records, duration, wall, line):
  """metrics.json and metrics.csv, and the first records printed (`line(record)` each)."""
  results.write_json(out / "metrics.json", records)
  results.write_csv(out / "metrics.csv", records)
  n_ok = sum(not r["fell"] for r in records)
  print(f"walked the full {duration:g} s: {n_ok}/{len(records)} in {wall:.1f} s wall")
  for r in records[:16]:
    print(line(r))
  if len(records) > 16:
    print(f"... {len(records) - 16} more in {out / 'metrics.json'}")


def check_common(args):
  """Options of both modes; fills in the defaults of those whose absence is checked."""
  if args.video_seconds is not None and args.video is None:
    raise ValueError("--video-seconds applies only with --video")
  args.video_seconds = 10.0 if args.video_seconds is None else args.video_seconds
  if not args.video_seconds > 0:
    raise ValueError(f"--video-seconds must be positive, got {args.video_seconds}")
  if args.video is not None:
    if pathlib.Path(args.video).exists() and not args.overwrite:
      raise ValueError(f"--video: {args.video} exists; pass --overwrite or choose another file")
  robots.check_timestep(args.timestep)
  if not args.duration > 0:
    raise ValueError(f"--duration must be positive, got {args.duration}")


def heuristic_c_disturbed(instances, duration, timestep):
  """The LIP heuristic's walks on C MuJoCo under disturbances: one batch (`reference.walk_batch`,
  controller in float64), records as `reference.walk_c`'s."""
  (env, pp), dt = walk.heuristic_inputs(instances, timestep)
  metrics, _, seconds, _ = reference.walk_batch(ctl.FOOT_X, policies.lip_foot_placement, jax.device_get(pp), instances,
                                                rollout.S1_BOUNDS, duration, timestep=dt)
  return [dict(**results.metric_record(metrics, k), **inst.record(), duration_s=seconds, engine="c")
          for k, inst in enumerate(instances)]


DISTURBANCES = dict(push="push (N s, forward)", lateral_push="lateral push (N s, toward +y)", slope="slope (degrees, uphill +)",
                    sensor_noise="sensor noise σ (m, rad; 10 σ on rates)", push_phase="push phase (fraction of the swing time)",
                    ground_height="highest step of uneven ground (m)")


def disturbance_sweeps(out, groups: dict, swept, duration):
  """For each disturbance swept over several magnitudes: per group of walkers (label → records)
  the fraction walking the whole `duration` at each magnitude, the magnitudes where it falls
  to one half (`stats.half_fall`) and the most frequent cause of the falls; disturbances.json,
  disturbances.csv and disturbance_<name>.png. Returns the summary."""
  summary, rows = {}, []
  for name, label in DISTURBANCES.items():
    values = swept.get(name, [])
    if len(values) < 2:
      continue
    curves, summary[name] = {}, {}
    for group, recs in groups.items():
      fractions = []
      for v in values:
        rs = [r for r in recs if abs(r.get(name, walk.PERTURB_DEFAULTS[name]) - v) < 1e-9]
        walked = [not r["fell"] for r in rs]
        fractions.append(float(np.mean(walked)) if rs else float("nan"))
        cause, share = stats.dominant_cause(stats.cause_tally(r["cause"] for r in rs))
        rows.append(dict(disturbance=name, magnitude=v, group=group, walkers=len(rs), walking_fraction=fractions[-1],
                         dominant_cause=cause, dominant_cause_share=share))
      below, above = stats.half_fall(values, fractions)
      summary[name][group] = dict(magnitudes=list(values), walking_fraction=fractions, half_fall_below=below,
                                  half_fall_above=above)
      curves[group] = (values, fractions)
    plots.disturbance_curves(curves, label, out / f"disturbance_{name}.png",
                             f"walking {duration:g} s against the {label.split(' (')[0]}")
  if rows:
    results.write_csv(out / "disturbances.csv", rows)
    results.write_json(out / "disturbances.json", summary)
    for name, per in summary.items():
      for group, s in per.items():
        half = ", ".join(f"{w} {v:.3g}" for w, v in (("below", s["half_fall_below"]), ("above", s["half_fall_above"]))
                         if v is not None) or "not within the range run"
        print(f"  {name:13s} {group:28s} half of the walkers fall at: {half}")
  return summary


def grid_maps(out, records, swept, duration, who: str):
  """Over a mass × length grid, per robot: robustness.csv, and maps of the fraction walking, their
  mean speed and the most frequent reason the others' walks ended."""
  g2 = {n: swept[n] for n in ("mass_scale", "length_scale")}
  ms, ls = g2["mass_scale"], g2["length_scale"]
  tables = {robot: replay.grid_table([r for r in records if r["robot"] == robot], g2)
            for robot in sorted({r["robot"] for r in records})}
  speeds = [t["mean_speed_mps"] for table in tables.values() for t in table if np.isfinite(t["mean_speed_mps"])]
  rows = []
  for robot, table in tables.items():
    rows += [dict(robot=robot, **t) for t in table]
    what = f"{robot}: {table[0]['learners']} {who} per cell"
    plots.grid_heatmap(table, "walking_fraction", ms, ls, out / f"robustness_walking_{robot}.png",
                       f"fraction walking {duration:g} s", what, vmin=0, vmax=1)
    plots.grid_heatmap(table, "mean_speed_mps", ms, ls, out / f"robustness_speed_{robot}.png",
                       "mean speed of those walking (m/s)", what,  # one colour scale for every robot
                       vmin=min(speeds, default=None), vmax=max(speeds, default=None))
    plots.cause_map(table, ms, ls, out / f"robustness_causes_{robot}.png", f"{what}: why walks ended")
  results.write_csv(out / "robustness.csv", rows)
  print(f"robustness table and maps (walking, speed, causes) in {out}")


def main_checkpoint(args):
  try:
    given = [n for n in EVAL_SWEPT if n not in VARIANT and getattr(args, n) is not None]
    if given:
      raise ValueError(f"--{given[0].replace('_', '-')}: with --checkpoint the task is the run's; "
                       "only the robot (--robot, --mass-scale, --length-scale, --hip-spacing-scale, --grid), --gain-law and "
                       "the disturbances (--slope, --push..., --sensor-noise, --noise-seed, --ground-height, "
                       "--ground-seed) vary")
    if args.policy is not None:
      raise ValueError("--policy: with --checkpoint the policies are the saved learners' (greedy)")
    check_common(args)
    grid = replay.parse_grid(args.grid) if args.grid else {}
    swept = {n: cli.swept_values(args, [n])[n] for n in VARIANT if getattr(args, n) is not None}
    both = [n for n in grid if n in swept]
    if both:
      raise ValueError(f"--grid {both[0]} and --{both[0].replace('_', '-')} both given; use one")
    swept.update(grid)
    variants = replay.sweep.product(swept) if swept else [{}]
    saved = replay.load(args.checkpoint, args.step)
    replay.check_uncommanded(saved.cfg)
    learners = replay.parse_learners("all" if args.learners is None else args.learners, len(saved.who))
    insts = replay.instances(saved, learners, variants)  # validated: robots and scales
    if any(i.ground_height for i in insts):
      terrain.check_duration(args.duration, saved.cfg.impl.bounds[1])
    if len({i.dims for i in insts}) > 1:
      raise ValueError("--robot: planar and 3D robots cannot share a batch; replay them apart")
    args.plot_instance = args.plot_instance or 0
    if not 0 <= args.plot_instance < len(insts):
      raise ValueError(f"--plot-instance must lie in [0, {len(insts) - 1}], got {args.plot_instance}")
    out = cli.prepare_out(args.out, ["metrics.json"], args.overwrite)
  except (ValueError, checkpoint.CheckpointError) as e:
    sys.exit(f"eval.py: error: {e}")

  dt = saved.cfg.timestep if args.timestep is None else args.timestep
  print(f"checkpoint step {saved.step} ({saved.cfg.implementation}, {len(saved.who)} learners): "
        f"{len(learners)} learner(s) × {len(variants)} variant(s), {args.duration:g} s each, engine "
        f"{args.engine}, dt {dt:g} s", flush=True)
  t0 = time.perf_counter()
  records, _ = replay.evaluate(saved, learners, insts, args.duration, engine=args.engine, timestep=args.timestep)
  wall = time.perf_counter() - t0
  write_records(out, records, args.duration, wall,
                lambda r: f"  learner {r['learner']:4d}" + cli.format_metrics(r)[1:])

  if "mass_scale" in swept and "length_scale" in swept:
    grid_maps(out, records, swept, args.duration, f"learner(s), {saved.cfg.implementation}")
  if any(len(swept.get(n, ())) > 1 for n in DISTURBANCES):  # the learners beside the LIP heuristic, same disturbances
    # The robot's own task (T_s 0.3 s, the LIP placement, the run's frontal plan) on each variant and disturbance, once.
    plain = [walk.Instance(**{n: getattr(i, n) for n in (*VARIANT, "frontal_plan")}) for i in insts]
    plain = list({tuple(sorted(p.record().items())): p for p in plain}.values())
    print(f"the LIP heuristic under the same disturbances: {len(plain)} walk(s) ...", flush=True)
    heur = (walk.run_heuristic(plain, args.duration, record_every=0, timestep=args.timestep)[0] if args.engine == "mjx"
            else heuristic_c_disturbed(plain, args.duration, args.timestep))
    results.write_csv(out / "heuristic_metrics.csv", heur)
    disturbance_sweeps(out, {f"learners ({saved.cfg.implementation})": records, "LIP heuristic": heur}, swept,
                       args.duration)

  k = args.plot_instance
  _, series = replay.evaluate(saved, [learners[k // len(variants)]], [insts[k]], args.duration,
                              record_every=10, engine=args.engine, timestep=args.timestep)
  one = cli.take(series, 0)
  if plot_walk(one, insts[k], out, cli.param_label(saved.cfg.impl.action),
               f"learner {records[k]['learner']} (seed {records[k]['seed']}), greedy", k):
    print(f"plots of instance {k} (learner {records[k]['learner']}) in {out}")
  if args.video:
    write_video(one, insts[k], args.video, args.video_seconds)


def main_speed(args):
  try:
    if args.checkpoint is None:
      raise ValueError("--speed-schedule needs --checkpoint (the learners that walk it)")
    if args.grid or any(getattr(args, n) is not None for n in EVAL_SWEPT):
      raise ValueError("--speed-schedule walks the checkpoints' own task and robot; drop --grid and the swept options")
    if args.compare and args.learners not in (None, "all"):
      raise ValueError("--learners picks learners of one run; with --compare every run's learners walk")
    args.settle_strides = speed.SETTLE_STRIDES if args.settle_strides is None else args.settle_strides
    if args.settle_strides < 0:
      raise ValueError(f"--settle-strides must be >= 0, got {args.settle_strides}")
    runs = [args.checkpoint, *(args.compare or [])]
    bounds = [tracking.saved_bounds(d, args.step if d == args.checkpoint else None) for d in runs]
    v_low, v_high = max(b[0] for b in bounds), min(b[1] for b in bounds)
    pairs = {name: speed.parse(name, (v_low, v_high)) for name in dict.fromkeys(args.speed_schedule)}
    seconds = {n: tracking.schedule_seconds(n, p) for n, p in pairs.items()}
    duration = args.duration if args.duration is not None else max(seconds.values())
    if not duration > 0:
      raise ValueError(f"--duration must be positive, got {duration}")
    out = cli.prepare_out(args.out, ["tracking.json"], args.overwrite)
    saved = [replay.load(d, args.step if d == args.checkpoint else None) for d in runs]
    learners = replay.parse_learners(args.learners or "all", len(saved[0].who))
  except (ValueError, checkpoint.CheckpointError) as e:
    sys.exit(f"eval.py: error: {e}")
  lengths = {n: seconds[n] if args.duration is None else duration for n in pairs}
  tracking.compare(runs, saved, learners, pairs, lengths, args.settle_strides, out, args.engine or "mjx")


# Options of one mode only: given in another, they are refused rather than ignored.
SPEED_ONLY = ("compare", "settle_strides")
NOT_WITH_SPEED = ("policy", "timestep", "video", "video_seconds", "plot_instance")


def check_mode(args):
  flag = lambda n: "--" + n.replace("_", "-")
  if args.speed_schedule:
    given = [n for n in NOT_WITH_SPEED if getattr(args, n) is not None]
    if given:
      raise ValueError(f"{flag(given[0])} does not apply with --speed-schedule: the learners walk the schedules at "
                       "their run's time step, drawn in tracking.png")
  else:
    given = [n for n in SPEED_ONLY if getattr(args, n) is not None]
    if given:
      raise ValueError(f"{flag(given[0])} applies only with --speed-schedule")


def main(argv=None):
  args = parse_args(argv)
  try:
    check_mode(args)
  except ValueError as e:
    sys.exit(f"eval.py: error: {e}")
  if args.speed_schedule:
    return main_speed(args)
  args.engine = args.engine or "mjx"
  if args.duration is None:
    args.duration = 100.0
  if args.checkpoint is not None:
    return main_checkpoint(args)
  for name in EVAL_SWEPT:
    if getattr(args, name) is None:
      setattr(args, name, cli.SWEPT[name][1])
  try:
    if args.grid:
      raise ValueError("--grid needs --checkpoint (the heuristic sweeps --mass-scale and --length-scale)")
    for name in ("step", "learners"):
      if getattr(args, name) is not None:
        raise ValueError(f"--{name} needs --checkpoint")
    if args.engine == "c":  # the C engine of the heuristic records no time series
      for name in ("video", "plot_instance"):
        if getattr(args, name) is not None:
          raise ValueError(f"--{name.replace('_', '-')}: the heuristic on --engine c records no time series to "
                           "draw (use --engine mjx)")
    check_common(args)
    instances, swept = cli.instances_from_args(args)
    if any(i.ground_height for i in instances):
      terrain.check_duration(args.duration, rollout.S1_BOUNDS[1])
    args.plot_instance = args.plot_instance or 0
    if not 0 <= args.plot_instance < len(instances):
      raise ValueError(f"--plot-instance must lie in [0, {len(instances) - 1}], got {args.plot_instance}")
    out = cli.prepare_out(args.out, ["metrics.json"], args.overwrite)
  except ValueError as e:
    sys.exit(f"eval.py: error: {e}")

  print(f"{len(instances)} instance(s) ({', '.join(f'{k}×{len(v)}' for k, v in swept.items())}), "
        f"{args.duration:g} s each, engine {args.engine}", flush=True)
  t0 = time.perf_counter()
  if args.engine == "mjx":
    records, series = walk.run_heuristic(instances, args.duration, timestep=args.timestep)
  else:
    records = (heuristic_c_disturbed(instances, args.duration, args.timestep) if any(i.perturbed for i in instances)
               else [reference.walk_c(inst, args.duration, timestep=args.timestep)[0] for inst in instances])
    series = None
  wall = time.perf_counter() - t0
  write_records(out, records, args.duration, wall, cli.format_metrics)
  if len(swept.get("mass_scale", ())) > 1 and len(swept.get("length_scale", ())) > 1:
    grid_maps(out, records, swept, args.duration, "walk(s) of the LIP heuristic")
  disturbance_sweeps(out, {"LIP heuristic": records}, swept, args.duration)
  if series is not None:
    k = args.plot_instance
    one = cli.take(series, k)
    if plot_walk(one, instances[k], out, cli.param_label(ctl.FOOT_X), f"instance {k}: heuristic policy", k):
      print(f"plots of instance {k} in {out}")
    if args.video:
      write_video(one, instances[k], args.video, args.video_seconds)

if __name__ == "__main__":
  main()
