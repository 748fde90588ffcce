"""A learning experiment: conditions × seeds as one batch of learners, run to completion in
chunks, with progress, and written to one directory.

A seed varies the learner's CMAC tiling offsets (drawn from `fold_in(key(base_seed), seed)`:
the shift of the whole lattice, or with `offsets="random"` each tiling's own), so the same
seed number gets the same tilings in every condition: conditions are compared on paired seeds.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
import time
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import checkpoint, learn, rollout, sharding, walk

SWEPT_FIELDS = ("robot", "mass_scale", "length_scale", "swing_time", "step_length", "initial_speed",
                "desired_speed", "ankle_control", "ankle_gain")
# Fields a saved run's conditions may lack, with the value those runs used: B_a was 20 N s for
# both robots before it became an option (session 4).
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
  return dict(learn=dataclasses.asdict(cfg), conditions=[dataclasses.asdict(c) for c in who.conditions],
              cond=list(who.cond), seeds=list(who.seeds), base_seed=base_seed, chunk_steps=chunk_steps,
              batch=len(who) if batch is None else batch)


def from_fingerprint(run: dict) -> tuple[learn.Config, Learners, int, int]:
  """(config, learners, base seed, padded batch size) of a saved fingerprint."""
  return (learn.Config.from_dict(run["learn"]),
          Learners(tuple(walk.Instance(**{**OLD_DEFAULTS, **c}) for c in run["conditions"]), tuple(run["cond"]),
                   tuple(run["seeds"])),
          run["base_seed"], run["batch"])


def setup(cfg: learn.Config, who: Learners, base_seed: int = 0):
  """Batch inputs and fresh learners: (model, g, gains, task, bounds, learners, dt)."""
  model, g, gains, task, dt = walk.build_batch(who.instances())
  bounds = walk.bounds(len(who), cfg.impl.bounds)
  keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(base_seed), s))(jnp.asarray(who.seeds))
  init, _ = learn.batch_fns(cfg, 1)
  return model, g, gains, task, bounds, init(model, g, task, keys), dt


def default_min_batch() -> int:
  """The smallest batch worth shrinking to (bench/results/throughput_*.json): on CPU a step
  costs 0.13 ms for 1 learner and 1.2 ms for 64; on an H100, 0.36 ms for 64, 0.45 ms for 1024
  and 0.64 ms for 4096, so below 4096 a smaller batch saves less than its new compile (15–25 s)
  costs (measured on the 1024 sweep: bench/results/swing_sweep_1024_h100_session7_minbatch64.json)."""
  return 16 if jax.default_backend() == "cpu" else 4096


def _pow2(n: int) -> int:
  """The smallest power of two ≥ n (n ≥ 1)."""
  return 1 << (n - 1).bit_length()


def _rows(tree, rows):
  """The learners `rows` of a batch (every array leaf's leading axis)."""
  return jax.tree.map(lambda x: x[rows] if isinstance(x, jax.Array) else x, tree)


def run(cfg: learn.Config, who: Learners, base_seed: int = 0, chunk_s: float = 10.0,
        progress: Callable[[dict], None] | None = None, max_wall_s: float | None = None,
        checkpoints: checkpoint.Checkpoints | None = None, checkpoint_every: int = 0, resume: bool = False,
        devices: int | None = None, min_batch: int | None = None):
  """Runs every learner to its target or trial limit (or until `max_wall_s` has passed, when
  `info["stopped_early"]` says so), sharded over all devices (or the first `devices`). With
  `checkpoints`, saves the batch every `checkpoint_every` chunks (0: only at the end) and at
  the end; `resume` continues from the latest checkpoint of the same run. Returns the final
  `learn.Learner` batch (numpy, `len(who)` learners) and run statistics.

  Before each chunk, the batch shrinks to the learners still running if that makes it a
  quarter of its size or less: the power of two at or above their count, not below
  `min_batch` (by default `default_min_batch()`, saved with the run), padded to the mesh; done
  learners then stop costing steps, and each new size compiles once. Learners never interact, but XLA
  on CPU computes a learner's floats differently in the last bits at another batch size
  (e.g. 64 against 256), and a walker's chaos can grow that into other trials: a shrunk run
  equals an unshrunk one in distribution, and itself bit for bit. Checkpoints hold the whole
  batch and which learners the batch held, so a resume continues with the same batches. Not
  with several processes.
  """
  cfg.validate()
  if min_batch is not None and min_batch < 1:
    raise ValueError(f"min_batch must be at least 1, got {min_batch}")
  mesh = sharding.mesh(devices)
  batch = sharding.padded_size(len(who), mesh)
  shrink = jax.process_count() == 1
  *inputs, dt = setup(cfg, who.padded(batch), base_seed)
  *batched, ln = inputs  # model, geometry, gains, task, bounds; the learners
  full_inputs, ln = sharding.put(tuple(batched), mesh), sharding.put(ln, mesh)
  args = full_inputs
  chunk = max(1, int(round(chunk_s / dt)))
  _, advance = learn.batch_fns(cfg, chunk)
  run_id = fingerprint(cfg, who, base_seed, chunk, batch)
  chunks, steps, sizes = 0, 0, []
  # While shrunk, `ln` holds the learners `rows` of the whole batch `full` (the first `real`
  # of them distinct; the rest pad to the batch size), and `merged()` is the whole batch.
  full, rows, real = None, None, 0

  def take(rows_):
    return sharding.put(_rows(full_inputs, rows_), mesh), sharding.put(_rows(full, rows_), mesh)

  if resume:
    ln, meta = checkpoints.restore(ln, run_id)
    chunks = meta["step"]
    kept = meta.get("extra", {})
    if "min_batch" not in kept:  # written before shrinking existed: go on as it ran, unshrunk
      shrink = False
    elif min_batch not in (None, kept["min_batch"]):
      raise ValueError(f"min_batch: the run was saved with {kept['min_batch']}, not {min_batch}")
    else:
      min_batch = kept["min_batch"]
    if kept.get("rows") is not None:  # saved while shrunk: that batch again
      if not shrink:
        raise checkpoint.CheckpointError("a checkpoint saved while the batch was shrunk resumes in one process only")
      full, rows, real = ln, np.asarray(kept["rows"]), kept["real"]
      args, ln = take(rows)
      sizes.append([chunks, len(rows), real])
  min_batch = default_min_batch() if min_batch is None else min_batch
  first = chunks
  t0 = time.perf_counter()

  def merged(fields=None):
    pick = (lambda l: l) if fields is None else (lambda l: tuple(getattr(l, f) for f in fields))
    if rows is None:
      return pick(ln)
    return jax.tree.map(lambda a, b: a.at[rows[:real]].set(b[:real]), pick(full), pick(ln))

  def held():
    """What a checkpoint records beside the whole batch: the shrinking floor and the batch held."""
    return dict(min_batch=min_batch, rows=None if rows is None else rows.tolist(), real=real)

  def counts():
    """Progress of the real learners (padding left out), fetched from every process."""
    done, ttt, trial = (x[:len(who)] for x in sharding.gather(merged(("done", "trials_to_target", "trial"))))
    return dict(sim_s=chunks * chunk * dt, wall_s=time.perf_counter() - t0, learners=len(who),
                done=int(done.sum()), succeeded=int((ttt > 0).sum()), trials=int(trial.sum() - (~done).sum())), done

  saved = chunks if resume else -1
  info, done = counts()
  while info["done"] < len(who):
    if max_wall_s is not None and time.perf_counter() - t0 > max_wall_s:
      break
    live = np.flatnonzero(~done)
    size = sharding.padded_size(max(min_batch, _pow2(len(live))), mesh)
    if shrink and size <= ln.done.shape[0] // 4:
      full, real = merged(), len(live)
      rows = np.concatenate([live, np.full(size - real, live[-1])])
      args, ln = take(rows)
      sizes.append([chunks, size, real])
    t = time.perf_counter()
    ln = advance(*args, ln)
    chunks += 1
    steps += chunk * ln.done.shape[0]
    info, done = counts()
    info["steps_per_s"] = ln.done.shape[0] * chunk / (time.perf_counter() - t)
    if checkpoints is not None and checkpoint_every and chunks % checkpoint_every == 0:
      checkpoints.save(chunks, merged(), run_id, held())
      saved = chunks
    if progress:
      progress(info)
  if checkpoints is not None and saved != chunks:
    checkpoints.save(chunks, merged(), run_id, held())
  info.update(counts()[0], chunks=chunks, total_physics_steps=steps, dt=dt, first_chunk=first, devices=mesh.size,
              batch=batch, shrunk=sizes)  # shrunk: [chunk, batch, learners running] per shrink
  info["stopped_early"] = info["done"] < len(who)
  return jax.tree.map(lambda x: x[:len(who)], sharding.gather(merged())), info


def summary(cfg: learn.Config, who: Learners, ln, dt: float) -> list[dict]:
  """One record per learner: seed, swept values, trials_to_target (None if not reached),
  success, and the last trial's walking metrics (the walking core's names)."""
  walking = rollout.summarize(ln.last, dt)
  out = []
  for k in range(len(who)):
    inst = who.conditions[who.cond[k]]
    ttt = int(ln.trials_to_target[k])
    rec = dict(learner=k, seed=who.seeds[k], condition=who.cond[k], implementation=cfg.implementation,
               **{f: getattr(inst, f) for f in SWEPT_FIELDS},
               trials_to_target=ttt if ttt > 0 else None, success=ttt > 0, done=bool(ln.done[k]),
               trials_run=int(np.sum(~np.isnan(ln.curve[k]))), max_trials=cfg.max_trials)
    rec.update({key: (bool(v[k]) if v.dtype == bool else int(v[k]) if key == "steps" else float(v[k]))
                for key, v in walking.items()})
    out.append(rec)
  return out


def write_curves(path: pathlib.Path, who: Learners, ln):
  """learning_curves.csv in long form: one row per learner and trial run."""
  with open(path, "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["learner", "seed", "condition", "trial", "walked_s", *SWEPT_FIELDS])
    for k in range(len(who)):
      inst = who.conditions[who.cond[k]]
      for t, v in enumerate(ln.curve[k]):
        if not np.isnan(v):
          w.writerow([k, who.seeds[k], who.cond[k], t + 1, f"{v:.3f}", *(getattr(inst, f) for f in SWEPT_FIELDS)])


def write_json(path: pathlib.Path, obj):
  path.write_text(json.dumps(obj, indent=1, default=lambda v: v.item() if isinstance(v, np.generic) else str(v)))


# Finer tiles than S1's default layout, for the tasks where what walks is a narrow band of the
# action in (ẋ⁺, x_ha⁺): S2's swing times, and S1's foot placement at long swing times (T_s 0.4
# learned in 24/24 runs with it, against 3/8 with the default; s1_swing_cmac_exploration.json).
# Each preset sets its own action tile (below).
FINE_CMAC = dict(tile_widths="0.25,0.05,1.0", tilings=32)

# Named presets: the rows of SPEC §4, and a small default sweep for a 2-core CPU.
# Each maps command-line option names to their values (swept options in the one syntax).
PRESETS = {
    "default": dict(implementation="s1", robot="spring_flamingo", swing_time="0.3", ankle_control="on,off",
                    num_seeds=4, max_trials=20),
    "s1": dict(implementation="s1", robot="spring_flamingo", swing_time="0.3", ankle_control="on",
               num_seeds=64, max_trials=100),
    "s1_limp": dict(implementation="s1", robot="spring_flamingo", swing_time="0.3", ankle_control="off",
                    num_seeds=64, max_trials=100),
    # 9 actions (0.09 m of x_f) per action tile: with weights at 0 and ties to the first action,
    # a new state's failures walk x_f up by one tile each, 0 → 0.09 → 0.18 m, and 0.18–0.20 is
    # what walks at T_s 0.5 (6 per tile took three failures to get there: median 54 against
    # 38.5 trials, 90.6–93.8 % against 96.5 % within 90 over 256 seeds; s1_swing_cmac_exploration.json).
    "s1_swing_sweep": dict(implementation="s1", robot="spring_flamingo", swing_time="0.2,0.3,0.4,0.5",
                           initial_speed="0", ankle_control="on", num_seeds=64, max_trials=150,
                           **FINE_CMAC, action_tile=9),
    # S2: action tiles 6 and 21 swing times wide on alternate tilings, so a failure also lowers
    # the half of the action set around the failed swing time at that state (medians SF 42.5,
    # M2 34 over 64 seeds each, H100, against 71 and 28 with 6 everywhere; 41 wide left 2 of 64
    # SF learners repeating one failing trial; results/learning/s2_cmac_exploration.json).
    # 300 trials: at 100 and B_a 20, a quarter to a half of the SF learners were still censored.
    "s2_sf": dict(implementation="s2", robot="spring_flamingo", step_length="0.3", num_seeds=64, max_trials=300,
                  **FINE_CMAC, action_tile="6,21"),
    "s2_m2": dict(implementation="s2", robot="m2", step_length="0.3", num_seeds=64, max_trials=300,
                  **FINE_CMAC, action_tile="6,21"),
    # S3: the fine layout with 9 actions (0.18 s of T_s) along the action axis, the fastest of the
    # layouts and step sizes tried on seeds 0-7 (results/learning/s3_reward_exploration.json).
    "s3_m2": dict(implementation="s3", robot="m2", step_length="0.25", num_seeds=64, max_trials=100,
                  **FINE_CMAC, action_tile=9),
    # S1 learned from scratch on every variant of a mass × length grid, both robots (issue 4).
    "robustness_grid": dict(implementation="s1", robot="spring_flamingo,m2", mass_scale="0.7:1.3:5",
                            length_scale="0.85:1.15:5", ankle_control="on", num_seeds=16, max_trials=100),
}
