"""A learning experiment: conditions × seeds as one batch of learners, run to completion in
chunks, with progress, and written to one directory.

A seed varies the learner's CMAC tiling offsets (drawn from `fold_in(key(base_seed), seed)`:
the shift of the whole lattice, or with `offsets="random"` each tiling's own), so the same
seed number gets the same tilings in every condition: conditions are compared on paired seeds.
"""

from __future__ import annotations

import csv
import dataclasses
import pathlib
import time
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import checkpoint, learn, results, rollout, sharding, shrinking, stats, walk

# Fields a saved run's conditions may lack (tests/fixtures/s1_b20_run's), with the value those
# runs used: B_a was 20 N s for both robots before it became an option.
OLD_DEFAULTS = dict(ankle_gain=20.0)


@dataclasses.dataclass(frozen=True)
class Learners:
  """Who is in the batch: learner k runs `conditions[cond[k]]` with seed `seeds[k]`."""

  conditions: tuple[walk.Instance, ...]
  cond: tuple[int, ...]
  seeds: tuple[int, ...]

  @staticmethod
  def grid(conditions: Sequence[walk.Instance], num_seeds: int, first_seed: int = 0) -> "Learners":
    if num_seeds < 1:
      raise ValueError(f"num_seeds must be at least 1, got {num_seeds}")
    pairs = [(c, first_seed + s) for c in range(len(conditions)) for s in range(num_seeds)]
    return Learners(tuple(conditions), tuple(p[0] for p in pairs), tuple(p[1] for p in pairs))

  def __len__(self):
    return len(self.cond)

  def padded(self, n: int) -> "Learners":
    """Padded to n learners with copies of the last (their results are dropped)."""
    extra = n - len(self)
    return Learners(self.conditions, self.cond + self.cond[-1:] * extra, self.seeds + self.seeds[-1:] * extra)

  def instances(self):
    return [self.conditions[c] for c in self.cond]


def fingerprint(cfg: learn.Config, who: Learners, base_seed: int, chunk_steps: int, batch: int | None = None) -> dict:
  """What makes a run: a checkpoint resumes only the run with the same fingerprint. `batch`:
  the learners padded to a multiple of the devices (len(who) on one device)."""
  return dict(learn=cfg.record(), conditions=[c.record() for c in who.conditions],
              cond=list(who.cond), seeds=list(who.seeds), base_seed=base_seed, chunk_steps=chunk_steps,
              batch=len(who) if batch is None else batch)


def from_fingerprint(run: dict) -> tuple[learn.Config, Learners, int, int]:
  """(config, learners, base seed, padded batch size) of a saved fingerprint."""
  return (learn.Config.from_dict(run["learn"]),
          Learners(tuple(walk.Instance(**{**OLD_DEFAULTS, **c}) for c in run["conditions"]), tuple(run["cond"]),
                   tuple(run["seeds"])),
          run["base_seed"], run["batch"])


def setup(cfg: learn.Config, who: Learners, base_seed: int = 0):
  """The batch's env, fresh learners and the physics time step: (env, learners, dt)."""
  env, dt = walk.build_batch(who.instances(), cfg.timestep, cfg.impl.bounds)
  keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(base_seed), s))(jnp.asarray(who.seeds))
  init, _ = learn.batch_fns(cfg, 1)
  return env, init(env, keys), dt


def default_min_batch() -> int:
  """The smallest batch worth shrinking to on the main devices: on CPU a step costs 0.13 ms
  for 1 learner and 1.2 ms for 64; on an H100, 0.36 ms for 64 and 0.45 ms for 1024 (a GPU
  step costs about its kernel count times the launch latency; bench/results/step_profile_*.json),
  so there a smaller batch saves less than its new compile costs, and the tail's CPU devices
  take the last learners instead."""
  return 16 if jax.default_backend() == "cpu" else 4096


def _to_host(ln: learn.Learner) -> learn.Learner:
  """A learner batch as numpy (PRNG keys as their raw data)."""
  return jax.tree.map(np.asarray, jax.device_get(ln._replace(key=jax.random.key_data(ln.key))))


def _from_host(ln: learn.Learner) -> learn.Learner:
  """The inverse of `_to_host` (keys wrapped where their data lies)."""
  return ln._replace(key=jax.random.wrap_key_data(ln.key))


def run(cfg: learn.Config, who: Learners, base_seed: int = 0, chunk_s: float = 10.0,
        progress: Callable[[dict], None] | None = None, max_wall_s: float | None = None,
        checkpoints: checkpoint.Checkpoints | None = None, checkpoint_every: int = 0, resume: bool = False,
        devices: int | None = None, min_batch: int | None = None, tail_devices: int | None = None,
        tail_per_device: int = 1):
  """Runs every learner to its target or trial limit (or until `max_wall_s` has passed, when
  `info["stopped_early"]` says so), sharded over all devices (or the first `devices`). With
  `checkpoints`, saves the batch every `checkpoint_every` chunks (0: only at the end) and at
  the end; `resume` continues from the latest checkpoint of the same run. Returns the final
  `learn.Learner` batch (numpy, `len(who)` learners) and run statistics.

  The batch shrinks to the learners still running (`shrinking.Shrinker`), not below
  `min_batch` (default `default_min_batch()`). With `tail_devices` > 0 (on a GPU), the last
  learners move to that many of the host's CPU devices once they fit `tail_per_device` per
  device. Both are saved with the run; a resume takes the batches its checkpoint held. Not
  with several processes.
  """
  cfg.validate()
  if min_batch is not None and min_batch < 1:
    raise ValueError(f"min_batch must be at least 1, got {min_batch}")
  mesh = sharding.mesh(devices)
  batch = sharding.padded_size(len(who), mesh)
  shrink = jax.process_count() == 1
  env, ln, dt = setup(cfg, who.padded(batch), base_seed)
  full_env, ln = sharding.put(env, mesh), sharding.put(ln, mesh)
  chunk = max(1, int(round(chunk_s / dt)))
  advance = shrinking.Compiler(learn.batch_fns(cfg, chunk)[1])
  run_id = fingerprint(cfg, who, base_seed, chunk, batch)
  chunks, steps, kept = 0, 0, {}
  if resume:
    ln, meta = checkpoints.restore(ln, run_id)
    chunks, kept = meta["step"], meta["extra"]
    for name, given in (("min_batch", min_batch), ("tail_devices", tail_devices)):
      if given is not None and given != (kept[name] or 0):
        raise ValueError(f"{name}: the run was saved with {kept[name]}, not {given}")
    min_batch, tail_devices, tail_per_device = kept["min_batch"], kept["tail_devices"], kept["tail_per_device"]
    if kept["rows"] is not None and not shrink:
      raise checkpoint.CheckpointError("a checkpoint saved while the batch was shrunk resumes in one process only")
  tail = sharding.cpu_mesh(tail_devices) if tail_devices and shrink else None
  shr = shrinking.Shrinker(mesh, default_min_batch() if min_batch is None else min_batch, tail, tail_per_device)
  full, env = None, full_env  # while shrunk: the whole batch on the host, and the held rows' env
  if kept.get("rows") is not None:
    shr.resume(kept, chunks)
    full = _to_host(ln)
    env, ln = shr.inputs(full_env), _from_host(shr.learners(full))
  for size in shr.sizes_ahead(len(who)):  # the tail's programs compile while the main batch runs
    advance.ahead(shrinking.abstract((full_env, ln), size, shr.tail_mesh(size)))
  first = chunks
  t0 = time.perf_counter()
  phases = {shrinking.MAIN: dict(chunks=0, wall_s=0.0, steps=0), shrinking.TAIL: dict(chunks=0, wall_s=0.0, steps=0)}

  def merged(fields=None):
    """The whole batch (or some of its fields): on the devices while unshrunk, numpy after."""
    pick = (lambda l: l) if fields is None else (lambda l: tuple(getattr(l, f) for f in fields))
    if full is None:
      return pick(ln)
    running = ln._replace(key=jax.random.key_data(ln.key)) if fields is None else ln
    return shr.merged(pick(full), pick(running))

  def counts():
    """Progress of the real learners (padding left out), fetched from every process."""
    done, ttt, trial = (x[:len(who)] for x in sharding.gather(merged(("done", "trials_to_target", "trial"))))
    return dict(sim_s=chunks * chunk * dt, wall_s=time.perf_counter() - t0, learners=len(who),
                done=int(done.sum()), succeeded=int((ttt > 0).sum()), trials=int(trial.sum() - (~done).sum())), done

  saved = chunks if resume else -1
  info, done = counts()
  try:
    while info["done"] < len(who):
      if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
        break
      live = np.flatnonzero(~done)
      move = shr.target(len(live), ln.done.shape[0]) if shrink else None
      if move:
        full = _to_host(merged()) if full is None else merged()
        shr.take(live, *move, chunks)
        env, ln = shr.inputs(full_env), _from_host(shr.learners(full))
      t = time.perf_counter()
      ln = advance(env, ln)
      chunks += 1
      steps += chunk * ln.done.shape[0]
      info, done = counts()
      wall = time.perf_counter() - t
      phase = phases[shr.where]
      phase.update(chunks=phase["chunks"] + 1, wall_s=phase["wall_s"] + wall, steps=phase["steps"] + chunk)
      info["steps_per_s"] = ln.done.shape[0] * chunk / wall
      info.update(chunks_run=chunks - first, compile_s=advance.seconds)  # by this process
      info["where"] = shr.where
      if checkpoints is not None and checkpoint_every and chunks % checkpoint_every == 0:
        checkpoints.save(chunks, merged(), run_id, shr.held())
        saved = chunks
      if progress:
        progress(info)
  finally:
    advance.close()
  if checkpoints is not None and saved != chunks:
    checkpoints.save(chunks, merged(), run_id, shr.held())
  info.update(counts()[0], chunks=chunks, total_physics_steps=steps, dt=dt, first_chunk=first, devices=mesh.size,
              batch=batch, shrunk=[e[:3] for e in shr.history], compile_s=advance.seconds,
              tail=dict(devices=0 if tail is None else tail.size, per_device=tail_per_device,
                        moved=[e for e in shr.history if e[3] == shrinking.TAIL]),
              phases=phases)  # shrunk: [chunk, batch, learners running] per shrink
  info["stopped_early"] = info["done"] < len(who)
  final = merged() if full is not None else _to_host(sharding.gather(merged()))
  return _from_host(jax.tree.map(lambda x: x[:len(who)], final)), info


def summary(cfg: learn.Config, who: Learners, ln, dt: float, frozen=None) -> list[dict]:
  """One record per learner: seed, swept values, trials_to_target (None if not reached),
  success, sim_s (simulated seconds until done), trial_causes (how many of its trials ended by
  each cause: `stats.cause_tally`), with `frozen` (`replay.frozen`: its final greedy
  policy walked) frozen_walked_s, frozen_success, frozen_cause and that walk's gait_period and
  gait_speed_swing_mps, under the frozen target trials_to_frozen (None if not reached),
  sim_s_to_target (the part the paper's target would have cost), evaluation_rounds and stalled,
  and the last trial's walking metrics (the walking core's names)."""
  walking = rollout.summarize(ln.last, dt)
  out = []
  for k in range(len(who)):
    inst = who.conditions[who.cond[k]]
    ttt, ttf = int(ln.trials_to_target[k]), int(ln.trials_to_frozen[k])
    rec = dict(learner=k, seed=who.seeds[k], condition=who.cond[k], implementation=cfg.implementation,
               **inst.record(),
               trials_to_target=ttt if ttt > 0 else None, success=ttt > 0, done=bool(ln.done[k]),
               trials_run=int(np.sum(~np.isnan(ln.curve[k]))), max_trials=cfg.max_trials)
    if frozen is not None:
      rec.update(frozen_walked_s=float(frozen.walked_s[k]), frozen_success=bool(frozen.walks[k]),
                 frozen_cause=str(frozen.cause[k]),
                 gait_period=frozen.gait_period[k], gait_speed_swing_mps=frozen.gait_speed_swing_mps[k])
    rec.update(sim_s=float(ln.steps[k]) * dt,  # simulated until done (or stopped)
               trial_causes=stats.cause_tally(rollout.cause_name(c) for c in ln.causes[k]))
    if cfg.target == "frozen":
      rec.update(trials_to_frozen=ttf if ttf > 0 else None, sim_s_to_target=float(ln.paper_steps[k]) * dt,
                 evaluation_rounds=int(ln.probe.rounds[k]), stalled=bool(ln.stalled[k]))
    rec.update(results.metric_record(walking, k))
    out.append(rec)
  return out


def write_curves(path: pathlib.Path, who: Learners, ln):
  """learning_curves.csv in long form: one row per learner and trial run, with its condition."""
  with open(path, "w", newline="") as f:
    w = csv.writer(f)
    fields = list(who.conditions[0].record())  # one robot layout per batch: the same fields throughout
    w.writerow(["learner", "seed", "condition", "trial", "walked_s", "cause", *fields])
    for k in range(len(who)):
      inst = who.conditions[who.cond[k]].record().values()
      for t, v in enumerate(ln.curve[k]):
        if not np.isnan(v):
          w.writerow([k, who.seeds[k], who.cond[k], t + 1, f"{v:.3f}", rollout.cause_name(ln.causes[k, t]), *inst])


@dataclasses.dataclass(frozen=True)
class Preset:
  """A named run: the train.py options it sets, typed (None: not set). Swept options are in
  sweep.py's syntax (a value, a list a,b,c or a range LO:HI:N), as on the command line."""

  implementation: str
  num_seeds: int
  max_trials: int
  robot: str
  swing_time: str | None = None
  step_length: str | None = None
  initial_speed: str | None = None
  ankle_control: str | None = None
  mass_scale: str | None = None
  length_scale: str | None = None
  tilings: int | None = None
  tile_widths: tuple[float, ...] | None = None
  action_tile: int | tuple[int, ...] | None = None  # a tuple cycles over the tilings
  speed_step: str | None = None
  initial_q: float | None = None
  frontal: str | None = None
  frontal_plan: str | None = None
  push: str | None = None

  def options(self) -> dict:
    """The options set, as config.json records them (a tuple as its command-line list a,b,c)."""
    return {f.name: ",".join(map(str, v)) if isinstance(v, tuple) else v
            for f in dataclasses.fields(self) if (v := getattr(self, f.name)) is not None}


# Finer tiles than S1's default layout, for the tasks where what walks is a narrow band of the
# action in (ẋ⁺, x_ha⁺): S2's swing times, and S1's foot placement at long swing times (T_s 0.4
# learned in 24/24 runs with it, against 3/8 with the default; s1_swing_cmac_exploration.json).
# Each preset sets its own action tile (below).
FINE_CMAC = dict(tile_widths=(0.25, 0.05, 1.0), tilings=32)

# Named presets: the paper's experiments (§VI), and a small default sweep for a 2-core CPU.
PRESETS = {
    "default": Preset("s1", 4, 20, robot="spring_flamingo", swing_time="0.3", ankle_control="on,off"),
    "s1": Preset("s1", 64, 100, robot="spring_flamingo", swing_time="0.3", ankle_control="on"),
    "s1_limp": Preset("s1", 64, 100, robot="spring_flamingo", swing_time="0.3", ankle_control="off"),
    # 9 actions (0.09 m of x_f) per action tile: with weights at 0 and ties to the first action,
    # a new state's failures walk x_f up by one tile each, 0 → 0.09 → 0.18 m, and 0.18–0.20 is
    # what walks at T_s 0.5 (6 per tile took three failures to get there: median 54 against
    # 38.5 trials, 90.6–93.8 % against 96.5 % within 90 over 256 seeds; s1_swing_cmac_exploration.json).
    "s1_swing_sweep": Preset("s1", 64, 150, robot="spring_flamingo", swing_time="0.2,0.3,0.4,0.5",
                             initial_speed="0", ankle_control="on", **FINE_CMAC, action_tile=9),
    # S2: action tiles 6 and 21 swing times wide on alternate tilings, so a failure also lowers
    # the half of the action set around the failed swing time at that state (medians SF 42.5,
    # M2 34 over 64 seeds each, H100, against 71 and 28 with 6 everywhere; 41 wide left 2 of 64
    # SF learners repeating one failing trial; results/explorations/s2_cmac_exploration.json).
    # 300 trials: at 100 and B_a 20, a quarter to a half of the SF learners were still censored.
    "s2_sf": Preset("s2", 64, 300, robot="spring_flamingo", step_length="0.3", **FINE_CMAC, action_tile=(6, 21)),
    "s2_m2": Preset("s2", 64, 300, robot="m2", step_length="0.3", **FINE_CMAC, action_tile=(6, 21)),
    # S3: the fine layout with 9 actions (0.18 s of T_s) along the action axis, the fastest of the
    # layouts and step sizes tried on seeds 0-7 (results/explorations/s3_reward_exploration.json).
    "s3_m2": Preset("s3", 64, 100, robot="m2", step_length="0.25", **FINE_CMAC, action_tile=9),
    # S3 following a desired speed drawn from 0.5-0.9 m/s every 4 strides, ẋ_d one more input
    # (speed.py), the fine layout with ẋ_d tiles 0.4 m/s wide (8 of 16 reached 100 s by ~100
    # trials each against 2 of 16 with 0.1 m/s), the step length scaled with ẋ_d (the swing
    # time that walks then changes little with the command: 16 of 16, median 64 trials) and
    # untried actions at Q −0.2, so that a tried swing time within ~0.4 m/s of the command is
    # kept rather than every untried one tried (16 of 16, median 34.5); seeds 0-15
    # (results/explorations/s3_speed_exploration.json).
    "s3_speed": Preset("s3_speed", 64, 200, robot="m2", step_length="0.25", tile_widths=(0.25, 0.05, 1.0, 0.4),
                       tilings=32, action_tile=9, speed_step="scaled", initial_q=-0.2),
    # Spring Flamingo keeps Table IV's constant step length and optimistic start: with M2's two
    # changes, 6 of 64 learners (seeds 50000-50063) had used up their 200 trials by 760 s
    # simulated, against 8 by 1560 s without (results/speed_following). S3 itself does not walk
    # this robot at a constant 0.7 m/s (0 of 16 learners, seeds 0-15, within 100 trials).
    "s3_speed_sf": Preset("s3_speed", 64, 200, robot="spring_flamingo", step_length="0.3",
                          tile_widths=(0.25, 0.05, 1.0, 0.4), tilings=32, action_tile=9),
    # S1 trained under a disturbance: a forward push of 4 N s (where half the S1 learners' final
    # policies fall, results/robustness) at half the swing time into the stride after 10
    # touch-downs of every trial; evaluated against S1's own under the same push sweep.
    "s1_pushed": Preset("s1", 64, 100, robot="spring_flamingo", swing_time="0.3", ankle_control="on", push="4"),
    # S1 on M2 in 3D: the sagittal foot placement learned (Table II), the frontal placement by
    # the controller's LIP formula; the default layout, as for Spring Flamingo's S1.
    "s1_m2_3d": Preset("s1", 64, 100, robot="m2_3d", swing_time="0.3", ankle_control="on"),
    # ... and both planes learned from scratch: the frontal placement corrected by a second learner.
    "s1_m2_3d_frontal": Preset("s1", 64, 200, robot="m2_3d", swing_time="0.3", ankle_control="on", frontal="learned"),
    # S2 and S3 on M2 in 3D, the frontal placement by formula under the capture plan (controller3d),
    # the planar presets' layouts. Under the stride plan no S2 or S3 learner walked 100 s (0 of 8
    # in every layout, exploration and controller change tried); under the capture plan 5 of 8 S2
    # learners did within 100 trials, and still none of S3's (every trial over within 1.2 s, most
    # falling backward and sideways; seeds 0-7; results/explorations/frontal_3d_exploration.json).
    # S2's untried actions at Q -0.2 (as s3_speed's): a tried swing time that walked a while is
    # kept rather than every untried one tried, where the 3D robot's shortest swings lift its
    # stance foot (7 of 8 and 5 of 8 within 100 trials on seeds 0-7 and 8-15; -0.1: 4/8, -0.3: 3/8
    # on 0-7; ibid., key initial_q_3d). And 64 tilings of the fine layout's widths, twice the
    # planar presets' resolution at the same breadth of generalization: 27 of 32 within 100
    # trials on seeds 0-31 against 19 of 32 with 32 tilings (ibid., key s2_3d_learner); on
    # seeds 60000-60063, 44 of 64 against 40 (results/m2_3d).
    "s2_m2_3d": Preset("s2", 64, 300, robot="m2_3d", step_length="0.3", tile_widths=FINE_CMAC["tile_widths"],
                       tilings=64, action_tile=(6, 21), frontal_plan="capture", initial_q=-0.2),
    "s3_m2_3d": Preset("s3", 64, 100, robot="m2_3d", step_length="0.25", **FINE_CMAC, action_tile=9,
                       frontal_plan="capture"),
    # S1 learned from scratch on every variant of a mass × length grid, both robots.
    "robustness_grid": Preset("s1", 16, 100, robot="spring_flamingo,m2", mass_scale="0.7:1.3:5",
                              length_scale="0.85:1.15:5", ankle_control="on"),
}
