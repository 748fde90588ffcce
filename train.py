"""Trains batches of CMAC Q-learners to walk (paper §VI) and writes one directory per run.

  python train.py                                  # small default sweep (≤ 5 min on 2 CPU cores)
  python train.py --preset s1 --out runs/s1        # a paper experiment: s1, s1_limp, s1_swing_sweep,
                                                   # s2_sf, s2_m2, s3_m2
  python train.py --preset s1 --swing-time 0.2:0.5:4 --ankle-control on,off --num-seeds 32

Swept options take a value `v`, a list `a,b,c` or a range `LO:HI:N`; several form their
Cartesian product, times --num-seeds, and all learners run as one batch (on the GPU when
there is one). Writes DIR/config.json, summary.json (one record per learner),
learning_curves.csv (long form), stats.json and plots. At the end every learner's final greedy
policy walks once with learning off (summary.json: frozen_walked_s, frozen_success, and the
regularity of that walk's gait: gait_period, gait_speed_swing_mps).
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import pathlib
import shutil
import sys
import time

import jax
import numpy as np

from mjxbiped import checkpoint, cli, experiment, learn, plots, replay, results, sharding, stats

# Options a resumed run may change; every other one is the saved run's.
RESUME_FREE = ("out", "resume", "overwrite", "max_wall_seconds", "checkpoint_every", "keep_checkpoints",
               "log_learner", "distributed", "coordinator", "num_processes", "process_id")


def parser(suppress: bool = False):
  """The command line; with `suppress`, parsing returns only the options actually given."""
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--preset", default="default", help=f"one of {', '.join(experiment.PRESETS)}")
  ap.add_argument("--out", default=None, help="output directory (default runs/PRESET)")
  ap.add_argument("--overwrite", action="store_true", help="replace the results of an earlier run in --out")
  ap.add_argument("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
  ap.add_argument("--checkpoint-every", type=int, default=10, help="save a checkpoint every K chunks (0: at the end only)")
  ap.add_argument("--keep-checkpoints", type=int, default=3, help="checkpoints kept in DIR/checkpoints")
  ap.add_argument("--devices", type=int, default=None, help="shard the learners over the first N devices (default: all)")
  ap.add_argument("--min-batch", type=int, default=None,
                  help="shrink the batch to the learners still running when that quarters it or more, "
                       "but not below this (default: 16 on CPU, 4096 on a GPU)")
  ap.add_argument("--tail-devices", type=int, default=None,
                  help="on a GPU, continue the last learners on this many of the host's CPU cores (one JAX "
                       "CPU device each) once they fit --tail-per-device per core; 0: never (default: every "
                       "core when the run is on a GPU)")
  ap.add_argument("--tail-per-device", type=int, default=1,
                  help="learners per CPU device when the tail moves there (1: 16 cores step 16 learners at a third "
                       "of a GPU step; 4 per core cost as much as the GPU)")
  ap.add_argument("--distributed", action="store_true",
                  help="join a multi-host run (jax.distributed.initialize; see README)")
  ap.add_argument("--coordinator", default=None, help="with --distributed: host:port of process 0")
  ap.add_argument("--num-processes", type=int, default=None, help="with --distributed: processes in the run")
  ap.add_argument("--process-id", type=int, default=None, help="with --distributed: this process's index")
  ap.add_argument("--peer-timeout", type=int, default=100,
                  help="with --distributed: seconds without word from a process before the others end the run "
                       "with an error naming it")
  ap.add_argument("--implementation", default=None, help="s1 (learn foot placement), s2, s3 (learn swing time)")
  ap.add_argument("--num-seeds", type=int, default=None, help="learners per condition")
  ap.add_argument("--first-seed", type=int, default=0, help="seeds are first-seed, first-seed + 1, ...")
  ap.add_argument("--base-seed", type=int, default=0, help="root of every learner's random key")
  ap.add_argument("--max-trials", type=int, default=None, help="trial limit per learner")
  ap.add_argument("--tilings", type=int, default=None, help="CMAC tilings")
  ap.add_argument("--tile-widths", default=None,
                  help="CMAC tile widths of ẋ⁺, x_ha⁺, l_step⁺ (m/s, m, m), and of ẋ_d (m/s) for s3_speed")
  ap.add_argument("--speed-range", default=None,
                  help="s3_speed: LO,HI (m/s) of the desired speeds drawn each change (default 0.5,0.9)")
  ap.add_argument("--speed-every", type=int, default=None,
                  help="s3_speed: strides between changes of the desired speed (default 4)")
  ap.add_argument("--speed-step", choices=["scaled", "constant"], default=None,
                  help="s3_speed: the desired step length constant (default, Table IV) or scaled with the desired speed")
  ap.add_argument("--action-tile", default=None,
                  help="CMAC tile width along the action, in actions; a list (e.g. 6,21) cycles over the tilings")
  ap.add_argument("--alpha", type=float, default=None, help="CMAC step size")
  ap.add_argument("--epsilon", type=float, default=None, help="ε-greedy exploration (0: greedy)")
  ap.add_argument("--initial-q", type=float, default=None,
                  help="Q of untried actions, in [R_f, 0] (default 0, optimistic: every untried action is tried)")
  ap.add_argument("--offsets", default=None,
                  help="CMAC tiling offsets the seed draws: random (each tiling its own) or lattice "
                       "(Albus's regular displacements, the whole lattice shifted)")
  ap.add_argument("--timestep", type=float, default=None, help="physics time step in s (default 0.002)")
  ap.add_argument("--frontal", choices=learn.FRONTAL_MODES, default=None,
                  help="a 3D robot's frontal placement: formula (default), the controller's LIP capture point; "
                       "learned, a second CMAC Q-learner's correction to it, beside the sagittal learner")
  ap.add_argument("--target", choices=learn.TARGETS, default=None,
                  help="when a learner is done: paper (default), at its first trial walking 100 s; frozen, once a "
                       "snapshot of its policy (greedy, learning off, walking beside the learning trials from the "
                       "first such trial on) walks 100 s too, from every --frozen-starts start")
  ap.add_argument("--frozen-starts", default=None, metavar="DV,...",
                  help="with --target frozen: initial-speed offsets (m/s) of further starts the snapshot must walk "
                       "from, e.g. --frozen-starts=-0.02,0.02 (a policy that walks from nearby starts also walks in "
                       "C MuJoCo); learning trials move to the start a snapshot fell from")
  ap.add_argument("--patience", type=int, default=None,
                  help="with --target frozen: stop a learner whose last K learning trials all walked 100 s while no "
                       "snapshot did (stalled; default 3, 0: never)")
  ap.add_argument("--chunk-seconds", type=float, default=10.0,
                  help="simulated seconds per jitted chunk: progress, checkpoints, batch shrinking and the "
                       "wall-time limit act between chunks")
  ap.add_argument("--max-wall-seconds", type=float, default=None,
                  help="stop after this much wall time; learners not done then count as not reached")
  ap.add_argument("--frozen-walk", choices=["on", "off"], default="on",
                  help="on: at the end, every learner's final greedy policy walks the target with learning off "
                       "(summary.json frozen_*); off: skip it (a run's results are otherwise the same)")
  ap.add_argument("--log-learner", type=int, default=0, help="learner whose actions are plotted per trial (Fig. 6)")
  cli.add_swept_args(ap, cli.SWEPT)
  if suppress:
    for a in ap._actions:
      a.default = argparse.SUPPRESS
  return ap


def parse_args(argv=None):
  return parser().parse_args(argv)


def resumed_args(args, argv):
  """The saved run's options, with those a resume may change taken from the command line."""
  saved = pathlib.Path(args.out or f"runs/{args.preset}") / "config.json"
  if not saved.is_file():
    raise ValueError(f"--resume: no run to resume in {saved.parent} (no config.json)")
  try:
    opt = json.loads(saved.read_text())["options"]
  except (json.JSONDecodeError, KeyError, TypeError):
    raise ValueError(f"--resume: {saved} is unreadable or not a train.py config") from None
  given = vars(parser(suppress=True).parse_args(argv))
  for k, v in given.items():
    if k not in RESUME_FREE and k in opt and str(v) != str(opt[k]):
      raise ValueError(f"--resume continues the run as saved in {saved}: --{k.replace('_', '-')} there is "
                       f"{opt[k]!r}, not {v!r} (drop the option, or start a new run)")
  merged = {**vars(args), **{k: v for k, v in opt.items() if k not in RESUME_FREE}}
  merged["out"] = str(saved.parent)
  return argparse.Namespace(**merged)


def _comma_list(name, text, cast, what):
  try:
    return tuple(cast(w) for w in str(text).split(","))
  except ValueError:
    raise ValueError(f"--{name.replace('_', '-')}: expected {what}, got {text!r}") from None


def _tile_widths(text):
  widths = _comma_list("tile_widths", text, float, "3 (s3_speed: 4) comma-separated numbers")
  if len(widths) not in (3, 4):
    raise ValueError(f"--tile-widths: expected 3 (s3_speed: 4) comma-separated widths, got {text!r}")
  return widths


def _action_tile(text):
  tiles = _comma_list("action_tile", text, int, "whole numbers, comma-separated")
  return tiles[0] if len(tiles) == 1 else tiles


def _speed_range(text):
  lo_hi = _comma_list("speed_range", text, float, "LO,HI in m/s")
  if len(lo_hi) != 2:
    raise ValueError(f"--speed-range: expected LO,HI, got {text!r}")
  return lo_hi


# The options whose command-line text is a list: how it becomes a typed value (a preset's own
# values are typed already).
TYPED = dict(tile_widths=_tile_widths, action_tile=_action_tile, speed_range=_speed_range,
             frozen_starts=lambda t: _comma_list("frozen_starts", t, float, "comma-separated offsets in m/s"))


def resolve(args):
  """Preset values under the command line's; returns (learn.Config, experiment.Learners, options)."""
  if args.preset not in experiment.PRESETS:
    raise ValueError(f"--preset: unknown preset {args.preset!r}; known: {', '.join(experiment.PRESETS)}")
  preset = experiment.PRESETS[args.preset]
  # opt: every option as config.json records it (and a resume reads it back as command-line
  # text); value: the typed value of each TYPED option set, the command line's parsed once.
  opt = dict(vars(args))
  value = {k: parse(opt[k]) for k, parse in TYPED.items() if opt[k] is not None}
  for k, v in preset.options().items():
    if opt[k] is None:
      opt[k], value[k] = v, getattr(preset, k)
  for name in cli.SWEPT:
    if opt[name] is None:
      opt[name] = cli.SWEPT[name][1]
  base = learn.Config()
  layout = base.cmac
  if "tile_widths" in value:
    layout = dataclasses.replace(layout, width=value["tile_widths"])
  if opt["tilings"] is not None:
    layout = dataclasses.replace(layout, n_tilings=opt["tilings"])
  if "action_tile" in value:
    layout = dataclasses.replace(layout, action_tile=value["action_tile"])
  command = base.command
  if "speed_range" in value:
    command = dataclasses.replace(command, low=value["speed_range"][0], high=value["speed_range"][1])
  if opt["speed_every"] is not None:
    command = dataclasses.replace(command, every=opt["speed_every"])
  if opt["speed_step"] is not None:
    command = dataclasses.replace(command, scale_step=opt["speed_step"] == "scaled")
  cfg = learn.Config(implementation=opt["implementation"] or "s1", cmac=layout, command=command,
                     max_trials=base.max_trials if opt["max_trials"] is None else opt["max_trials"],
                     alpha=base.alpha if opt["alpha"] is None else opt["alpha"],
                     epsilon=base.epsilon if opt["epsilon"] is None else opt["epsilon"],
                     initial_q=base.initial_q if opt["initial_q"] is None else opt["initial_q"],
                     offsets=opt["offsets"] or base.offsets,
                     timestep=base.timestep if opt["timestep"] is None else opt["timestep"],
                     target=opt.get("target") or base.target, frontal=opt.get("frontal") or base.frontal,
                     frozen_starts=value.get("frozen_starts", ()),
                     patience=base.patience if opt.get("patience") is None else opt["patience"]).validate()
  if opt.get("patience") is not None and cfg.target != "frozen":
    raise ValueError("--patience: only the frozen target stops stalled learners (--target frozen)")
  ns = argparse.Namespace(**{n: str(opt[n]) for n in cli.SWEPT if opt[n] is not None})
  conditions, swept = cli.instances_from_args(ns)
  if cfg.frontal == "learned" and any(c.dims == 2 for c in conditions):
    raise ValueError("--frontal learned: the frontal plane is a 3D robot's (m2_3d); the planar robots have none")
  who = experiment.Learners.grid(conditions, 1 if opt["num_seeds"] is None else opt["num_seeds"], args.first_seed)
  if not 0 <= args.log_learner < len(who):
    raise ValueError(f"--log-learner must lie in [0, {len(who) - 1}], got {args.log_learner}")
  if not args.chunk_seconds > 0:
    raise ValueError(f"--chunk-seconds must be positive, got {args.chunk_seconds}")
  if args.checkpoint_every < 0 or args.keep_checkpoints < 1:
    raise ValueError("--checkpoint-every must be >= 0 and --keep-checkpoints >= 1")
  if args.min_batch is not None and args.min_batch < 1:
    raise ValueError(f"--min-batch must be at least 1, got {args.min_batch}")
  if args.tail_devices is not None and args.tail_devices < 0 or args.tail_per_device < 1:
    raise ValueError(f"--tail-devices must be >= 0 and --tail-per-device >= 1, got {args.tail_devices} and "
                     f"{args.tail_per_device}")
  opt["out"] = opt["out"] or f"runs/{args.preset}"
  return cfg, who, swept, opt


def condition_label(inst, swept):
  varied = [n for n, v in swept.items() if len(v) > 1]
  return ", ".join(f"{n}={getattr(inst, n)}" for n in varied) or inst.robot


def grid_plots(out, records, swept, cfg):
  """Per robot, heatmaps over the mass × length grid: median trials to target (censored) and
  the fraction of learners that reached it, and the most frequent way their trials ended."""
  ms, ls = swept["mass_scale"], swept["length_scale"]
  causes = all("trial_causes" in r for r in records)  # runs saved before trials kept a cause lack them
  def cell(rs):
    cause, share = stats.dominant_cause(stats.cause_tally(n for r in rs for n, c in r.get("trial_causes", {}).items()
                                                          for _ in range(c)))
    return dict(**stats.describe([r["trials_to_target"] for r in rs], cfg.max_trials), dominant_cause=cause,
                dominant_cause_share=share)
  tables = {robot: results.on_grid([r for r in records if r["robot"] == robot], dict(mass_scale=ms, length_scale=ls),
                                   cell) for robot in swept["robot"]}
  medians = [row["median"] for table in tables.values() for row in table]  # one colour scale for every robot
  laws = sorted({r.get("gain_law", "nominal") for r in records})
  for robot, table in tables.items():
    what = f"{robot}, {cfg.implementation}, {'/'.join(laws)} gains, {table[0]['n']} seeds per cell"
    plots.grid_heatmap(table, "median", ms, ls, out / f"grid_trials_to_target_{robot}.png",
                       f"median trials to 100 s (not reached: {cfg.max_trials + 1})", what, fmt="{:g}",
                       vmin=min(medians), vmax=max(medians), counts=True)
    plots.grid_heatmap(table, "success", ms, ls, out / f"grid_success_{robot}.png", "fraction reaching 100 s", what,
                       vmin=0, vmax=1)
    if causes:
      plots.cause_map(table, ms, ls, out / f"grid_causes_{robot}.png", f"{what}: why trials ended", "success", "reach")


def gpu_expected() -> bool:
  """Whether JAX will find a GPU (checked before it starts: the CPU device count is fixed then)."""
  platforms = os.environ.get("JAX_PLATFORMS", "")
  return (not platforms or any(p in platforms for p in ("cuda", "gpu"))) and bool(glob.glob("/dev/nvidia[0-9]*"))


def main(argv=None):
  args = parse_args(argv)
  # The tail's CPU devices: one per core, fixed before JAX starts its backends.
  if args.tail_devices != 0 and not args.distributed and gpu_expected():
    jax.config.update("jax_num_cpu_devices", max(os.cpu_count() or 1, args.tail_devices or 0))
  if args.distributed:
    sharding.init_distributed(args.coordinator, args.num_processes, args.process_id, args.peer_timeout)
  try:
    if args.resume and args.overwrite:
      raise ValueError("--resume and --overwrite exclude each other")
    if args.resume:
      args = resumed_args(args, argv)
    cfg, who, swept, opt = resolve(args)
    if args.resume:
      out = pathlib.Path(opt["out"])
    else:
      out = cli.prepare_out(opt["out"], ["summary.json", "config.json", "checkpoints"], args.overwrite,
                            hint="--resume to continue it, --overwrite to replace it")
      shutil.rmtree(out / "checkpoints", ignore_errors=True)  # only reached with --overwrite
    ckpt = checkpoint.Checkpoints(out / "checkpoints", keep=args.keep_checkpoints)
    if args.resume:
      ckpt.latest()  # refuse early when there is nothing to resume
    mesh = sharding.mesh(args.devices)
    on_gpu = jax.default_backend() != "cpu"
    if args.tail_devices and not on_gpu:
      raise ValueError("--tail-devices moves a GPU batch's last learners to CPU cores; this run is on the CPU")
    # None on a resume: the run's own; a fresh run on a GPU: every core.
    tail_devices = args.tail_devices if args.tail_devices is not None or args.resume else (
        len(jax.local_devices(backend="cpu")) if on_gpu and not args.distributed else 0)
  except (ValueError, checkpoint.CheckpointError) as e:
    sys.exit(f"train.py: error: {e}")

  dev = jax.devices()[0]
  lead = jax.process_index() == 0  # writes the merged results (multi-host)
  print(f"preset {args.preset}: {len(who.conditions)} condition(s) × {opt['num_seeds']} seed(s) = {len(who)} "
        f"learners, {cfg.implementation}, ≤ {cfg.max_trials} trials each, on {mesh.size} × {dev.platform} "
        f"({dev.device_kind})", flush=True)
  if not args.resume and lead:
    results.write_json(out / "config.json", dict(
        preset=args.preset, options=opt, learn=cfg.record(), implementation=dataclasses.asdict(cfg.impl),
        conditions=[c.record() for c in who.conditions], seeds=sorted(set(who.seeds)),
        seed_varies=f"CMAC tiling offsets ({cfg.offsets}), from fold_in(key(base_seed), seed)",
        device=f"{dev.platform} ({dev.device_kind})", versions=checkpoint.versions()))

  def progress(i):
    if i["chunks_run"] == 1:
      print(f"  compiled the learning step in {i['compile_s']:.0f} s", flush=True)
    print(f"  sim {i['sim_s']:7.0f} s | wall {i['wall_s']:6.0f} s | trials {i['trials']:6d} | "
          f"done {i['done']}/{i['learners']} | reached 100 s {i['succeeded']} | {i['steps_per_s']:.3g} steps/s"
          + (" | tail on CPU" if i.get("where") == "tail" else ""), flush=True)

  print(f"compiling the learning step for {len(who)} learners ({cfg.implementation}) ...", flush=True)
  try:
    ln, info = experiment.run(cfg, who, args.base_seed, args.chunk_seconds, progress, args.max_wall_seconds,
                              ckpt, args.checkpoint_every, args.resume, args.devices, args.min_batch,
                              tail_devices, args.tail_per_device)
  except (checkpoint.CheckpointError, ValueError) as e:
    if args.distributed and "Gloo" in str(e):  # a collective found a peer gone
      sys.exit(f"train.py: error: another process of the run stopped (the coordination service names it); "
               f"restart every process with --resume to continue from the last checkpoint: {e}")
    sys.exit(f"train.py: error: {e}")
  if args.resume:
    print(f"resumed from checkpoint step {info['first_chunk']} of {out / 'checkpoints'}")
  if info["stopped_early"]:
    print(f"stopped at the wall-time limit: {info['learners'] - info['done']} learner(s) not done "
          f"(their {'trials_to_frozen' if cfg.target == 'frozen' else 'trials_to_target'} is null; "
          "stats.json records stopped_early)")
  # Every learner's final greedy policy walks with learning off: the weights a learner ends with
  # are not those of the trial that walked (it learns during that trial too).
  t = time.perf_counter()
  if args.frozen_walk == "on":
    print(f"walking every final greedy policy {cfg.target_s:g} s with learning off ...", flush=True)
  frozen = replay.frozen(cfg, who, learn.policy_state(cfg, ln), args.devices, ln.command) if args.frozen_walk == "on" else None
  info["frozen_walk_wall_s"] = time.perf_counter() - t
  records = experiment.summary(cfg, who, ln, info["dt"], frozen)
  if jax.process_count() > 1:  # each process's share: the learners on its devices
    per = info["batch"] // jax.process_count()
    mine = range(jax.process_index() * per, min((jax.process_index() + 1) * per, len(who)))
    results.write_json(out / f"summary.process{jax.process_index()}.json", [records[k] for k in mine])
    if not lead:
      return
  results.write_json(out / "summary.json", records)
  experiment.write_curves(out / "learning_curves.csv", who, ln)

  by_cond = {}
  for c, inst in enumerate(who.conditions):
    ks = [k for k in range(len(who)) if who.cond[k] == c]
    ttt = [records[k]["trials_to_target"] for k in ks]
    by_cond[condition_label(inst, swept)] = dict(
        condition=inst.record(), **stats.describe(ttt, cfg.max_trials, within=90),
        mean_speed_mps=float(np.mean([records[k]["mean_speed_mps"] for k in ks if records[k]["success"]] or [np.nan])),
        frozen_success=float(np.mean([records[k]["frozen_success"] for k in ks])) if frozen else None,
        gait=stats.gait_tally([records[k] for k in ks]) if frozen else None,
        trial_causes=stats.cause_tally(n for k in ks for n, c in records[k]["trial_causes"].items() for _ in range(c)),
        frozen_causes=stats.cause_tally(records[k]["frozen_cause"] for k in ks) if frozen else None, learners=ks)
    if cfg.target == "frozen":  # the trials to a walking snapshot, and their cost
      by_cond[condition_label(inst, swept)]["frozen_target"] = stats.frozen_cost([records[k] for k in ks],
                                                                                 cfg.max_trials)
  results.write_json(out / "stats.json", dict(run=info, conditions=by_cond))
  ph = info["phases"]
  print(f"done in {info['wall_s']:.0f} s wall (main batch {ph['main']['wall_s']:.0f} s, CPU tail {ph['tail']['wall_s']:.0f} s; "
        f"{info['compile_s']:.0f} s of it waiting on compiles), "
        f"{info['total_physics_steps'] / info['wall_s']:.3g} physics steps/s; frozen policies walked in "
        f"{info['frozen_walk_wall_s']:.0f} s")
  for label, s in by_cond.items():
    print(f"  {label:30s} reached {cfg.target_s:g} s: {s['success']:.0%}  median {s['median']:g}  p90 {s['p90']:g} "
          f"trials (censored at {cfg.max_trials} + 1)"
          + (f"; frozen policy walks {cfg.target_s:g} s: {s['frozen_success']:.0%}" if frozen else ""))
    ended = ", ".join(f"{n} {c}" for n, c in s["trial_causes"].items()) or "none"
    fell = ", ".join(f"{n} {c}" for n, c in (s["frozen_causes"] or {}).items())
    print(f"  {'':30s} trials ended by: {ended}" + (f"; frozen walks that fell: {fell}" if fell else ""))
    if frozen and s["gait"]["measured"]:
      print(f"  {'':30s} {stats.gait_line(s['gait'])}")
    if "frozen_target" in s:
      print(f"  {'':30s} {stats.frozen_line(s['frozen_target'])}")

  if all(len(swept.get(n, ())) > 1 for n in ("mass_scale", "length_scale")):
    grid_plots(out, records, swept, cfg)

  curves = {label: ln.curve[s["learners"]] for label, s in by_cond.items()}
  plots.learning_curves(curves, out / "learning_curves.png", cfg.target_s, cfg.max_trials,
                        title=f"{args.preset}: {cfg.implementation}")
  k = args.log_learner
  ran = int(np.sum(~np.isnan(ln.curve[k])))
  chosen = sorted({t for t in (1, 5, 10, 15, ran - 1, ran) if 1 <= t <= ran})
  plots.stride_sequences(ln.log[k], chosen, out / "stride_sequences.png",
                         action_label=cli.param_label(cfg.impl.action),
                         title=f"learner {k} (seed {who.seeds[k]}): actions and ẋ⁺ per stride")
  print(f"results in {out}")


if __name__ == "__main__":
  main()
