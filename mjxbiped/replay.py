"""Saved learners replayed: their greedy policies walk, on their own or other robot variants.

A checkpoint's fingerprint rebuilds the run's config and learners; the CMAC of each chosen
learner then drives `rollout.simulate` greedily (ε = 0, ties to the first action) for every
variant, all in one batch: evaluation instance = (learner, variant); or the same controller
and CMAC in float64 on C MuJoCo (`reference.walk_batch`). `frozen` walks the final policies of
a finished run's learners, learning off, and reads the regularity of their gaits from the last
strides. Learners of a commanded speed (`s3_speed`) walk only under a schedule of ẋ_d: `frozen`
draws them their training schedule, `tracking` lists them.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import agent, checkpoint, experiment, learn, reference, results, rollout, sharding, speed, stats, sweep, walk

GRID_NAMES = ("mass_scale", "length_scale", "hip_spacing_scale")
GRID_RANGE = (0.5, 2.0)  # scale factors a robustness grid may take (models stay physical)


@dataclasses.dataclass(frozen=True)
class Saved:
  cfg: learn.Config
  who: experiment.Learners
  agents: agent.AgentState  # batched over the run's learners (numpy); with a frontal learner, (sagittal, frontal)
  step: int
  meta: dict


def load(directory, step: int | None = None) -> Saved:
  """The learners of checkpoint `step` (default: the latest) under `directory`."""
  ckpt = checkpoint.Checkpoints(directory, read_only=True)
  meta = ckpt.meta(step)
  try:
    cfg, who, base_seed, batch = experiment.from_fingerprint(meta["run"])
    cfg.validate()
  except (KeyError, TypeError, ValueError) as e:
    raise checkpoint.CheckpointError(f"{ckpt.directory}: its run description is unreadable ({e})") from None
  fresh = experiment.setup(cfg, who.padded(batch), base_seed)[1]
  agents, meta = ckpt.restore_part(".agent", fresh.agent, step=meta["step"])
  if cfg.frontal == "learned":
    agents = (agents, ckpt.restore_part(".frontal", fresh.frontal, step=meta["step"])[0])
  agents = jax.tree.map(lambda x: np.asarray(x)[:len(who)], jax.device_get(agents))
  return Saved(cfg, who, agents, meta["step"], meta)


def parse_learners(text: str, n: int) -> list[int]:
  """`all` or `i,j,...` (indices into the run's learners)."""
  if str(text).strip() == "all":
    return list(range(n))
  try:
    ks = [int(v) for v in str(text).split(",")]
  except ValueError:
    raise ValueError(f"--learners: expected 'all' or indices i,j,..., got {text!r}") from None
  bad = [k for k in ks if not 0 <= k < n]
  if bad:
    raise ValueError(f"--learners: {bad} outside the checkpoint's learners 0..{n - 1}")
  return ks


def parse_grid(items: Sequence[str]) -> dict[str, list[float]]:
  """`name=VALUES` items (VALUES in the swept syntax), name in GRID_NAMES, each at most once."""
  grid = {}
  for item in items:
    name, sep, text = str(item).partition("=")
    name = name.strip().replace("-", "_")
    if not sep:
      raise ValueError(f"--grid: expected NAME=VALUES (e.g. mass_scale=0.7:1.3:7), got {item!r}")
    if name not in GRID_NAMES:
      raise ValueError(f"--grid: unknown quantity {name!r}; known: {', '.join(GRID_NAMES)}")
    if name in grid:
      raise ValueError(f"--grid: {name} given twice")
    values = sweep.parse_values(f"grid {name}", text)
    lo, hi = GRID_RANGE
    out = [v for v in values if not lo <= v <= hi]
    if out:
      raise ValueError(f"--grid: {name} values {out} outside [{lo}, {hi}]")
    grid[name] = values
  return grid


def instances(saved: Saved, learners: Sequence[int], variants: Sequence[dict]) -> list[walk.Instance]:
  """One instance per (learner, variant), learner-major: the learner's task on the variant."""
  out = []
  for k in learners:
    base = saved.who.conditions[saved.who.cond[k]]
    out += [dataclasses.replace(base, **v).validate() for v in variants]
  return out


greedy = learn.greedy  # the policy of saved learners, as learning evaluates its snapshots


def check_uncommanded(cfg: learn.Config):
  if cfg.impl.commanded:
    raise ValueError(f"{cfg.implementation} learners walk to a commanded speed: replay them under a schedule "
                     "(eval.py --speed-schedule)")


def walk_mjx(cfg: learn.Config, agents: agent.AgentState, insts: Sequence[walk.Instance], duration: float,
             record_every: int = 0, timestep: float | None = None, mesh=None):
  """Instance i walks from its standing start under agent i's greedy policy on MJX, learning
  off, at `timestep` (default the run's), split over `mesh` (default one device). Returns
  (metrics as rollout.summarize's, Record series or None, seconds simulated)."""
  env, dt = walk.build_batch(insts, cfg.timestep if timestep is None else timestep, cfg.impl.bounds)
  n_steps = int(round(duration / dt))
  args = (env, jax.tree.map(jnp.asarray, agents))
  if mesh is not None:
    args = sharding.put(args, mesh)
  every = min(record_every, n_steps)
  sim, rec = rollout.simulate(cfg.impl.action, greedy(cfg), n_steps, every)(*args)
  return rollout.summarize(sharding.gather(sim.metrics), dt), (sharding.gather(rec) if every else None), n_steps * dt


class Strides(NamedTuple):
  """A walk's last `KEPT_STRIDES` stride starts while alive, a ring: stride j in slot j % KEPT_STRIDES."""

  action: jax.Array  # the action value taken
  speed: jax.Array  # ẋ⁺ then (m/s)
  n: jax.Array  # stride starts while alive


KEPT_STRIDES = 32  # more than stats.GAIT_STRIDES


def walk_strides(action: str, policy, n_steps: int):
  """`rollout.simulate` without a record, keeping the walk's last stride starts: a jitted
  (env, policy params) → (final Sim, Strides), batched."""
  def one(env, pparams):
    def step(carry, _):
      sim, log = carry
      alive = sim.metrics.alive
      sim, ev, _ = rollout.sim_step(action, policy, env, pparams, sim)
      put, j = ev.stride_start & alive, log.n % KEPT_STRIDES
      row = (sim.gait.param, ev.obs.speed)  # the action the stride began with
      log = Strides(*(c.at[j].set(jnp.where(put, v, c[j])) for c, v in zip(log[:2], row)), log.n + put)
      return (sim, log), None
    nan = jnp.full(KEPT_STRIDES, jnp.nan, jnp.float32)
    return jax.lax.scan(step, (rollout.init(env), Strides(nan, nan, jnp.int32(0))), None, length=n_steps)[0]
  return jax.jit(lambda env, pparams: jax.vmap(one, in_axes=(rollout.env_axes(env), 0))(env, pparams))


def last_strides(log: Strides, k: int) -> tuple[np.ndarray, np.ndarray]:
  """Walker k's kept stride starts, oldest first: (actions, ẋ⁺) (host side)."""
  n = int(log.n[k])
  slots = (np.arange(max(n - KEPT_STRIDES, 0), n)) % KEPT_STRIDES
  return np.asarray(log.action[k])[slots], np.asarray(log.speed[k])[slots]


class Frozen(NamedTuple):
  """Per learner, its final greedy policy walked frozen: seconds walked, whether it walked the
  whole target, the gait of a walk that did (`stats.gait_regularity` of its last strides;
  None where it fell, and under a changing command), and why one that fell did
  (`rollout.cause_name`)."""

  walked_s: np.ndarray
  walks: np.ndarray
  gait_period: list
  gait_speed_swing_mps: list
  cause: np.ndarray


def frozen(cfg: learn.Config, who: experiment.Learners, agents: agent.AgentState, devices: int | None = None,
           commands: speed.Command | None = None) -> Frozen:
  """Every learner's final greedy policy walked for `cfg.target_s` from the standing start,
  learning off, on the run's devices. A commanded implementation walks under each learner's
  `commands` (its training schedule, drawn as for its first trial)."""
  mesh = sharding.mesh(devices)
  n = sharding.padded_size(len(who), mesh)
  rows = np.minimum(np.arange(n), len(who) - 1)  # padded with copies of the last learner
  pick = lambda tree: jax.tree.map(lambda x: np.asarray(x)[rows], tree)
  env, dt = walk.build_batch(who.padded(n).instances(), cfg.timestep, cfg.impl.bounds)
  n_steps = int(round(cfg.target_s / dt))
  log = None
  if cfg.impl.commanded:
    cmds = speed.restart(pick(commands), True)
    fn = speed.simulate(cfg.impl.action, greedy(cfg), n_steps, 1, cfg.command.scale_step)
    sim, _ = fn(*sharding.put((env, jax.tree.map(jnp.asarray, pick(agents)), jax.tree.map(jnp.asarray, cmds)), mesh))
  else:
    sim, log = walk_strides(cfg.impl.action, greedy(cfg), n_steps)(
        *sharding.put((env, jax.tree.map(jnp.asarray, pick(agents))), mesh))
    log = sharding.gather(log)
  metrics = rollout.summarize(sharding.gather(sim.metrics), dt)
  walks = ~metrics["fell"][:len(who)]
  gaits = [stats.gait_regularity(*last_strides(log, k)) if log is not None and walks[k] else (None, None)
           for k in range(len(who))]
  return Frozen(metrics["walked_s"][:len(who)], walks, [g[0] for g in gaits], [g[1] for g in gaits],
                metrics["cause"][:len(who)])


ENGINES = ("mjx", "c")


def evaluate(saved: Saved, learners: Sequence[int], insts: Sequence[walk.Instance], duration: float,
             record_every: int = 0, engine: str = "mjx", timestep: float | None = None):
  """Walks every instance (learner-major, len(insts) a multiple of len(learners)) for
  `duration` s on `engine` (mjx, or c: C MuJoCo, controller and CMAC in float64) at
  `timestep` (default the run's); returns (per-instance metric dicts, Record series or None)."""
  if engine not in ENGINES:
    raise ValueError(f"engine: unknown {engine!r}; known: {', '.join(ENGINES)}")
  per = len(insts) // len(learners)
  rows = np.repeat(np.asarray(learners), per)
  states = jax.tree.map(lambda x: np.asarray(x)[rows], saved.agents)
  check_uncommanded(saved.cfg)
  dt = saved.cfg.timestep if timestep is None else timestep
  if engine == "mjx":
    metrics, rec, seconds = walk_mjx(saved.cfg, states, insts, duration, record_every, dt)
  else:
    metrics, rec, seconds, _ = reference.walk_batch(saved.cfg.impl.action, greedy(saved.cfg, jnp.float64), states,
                                                    insts, saved.cfg.impl.bounds, duration, record_every, dt)
  records = []
  for i, (k, inst) in enumerate(zip(rows, insts)):
    r = dict(learner=int(k), seed=saved.who.seeds[k], **inst.record())
    r.update(results.metric_record(metrics, i))
    r.update(duration_s=seconds, engine=engine, timestep=dt)
    records.append(r)
  return records, rec


def grid_table(records: Sequence[dict], grid: dict[str, list[float]]) -> list[dict]:
  """Per grid cell: walks, fraction walking the whole duration, their mean speed, and why the
  others ended (`stats.cause_tally`, and its most frequent cause and that one's share)."""
  def walking(rs):
    ok = [r for r in rs if not r["fell"]]
    tally = stats.cause_tally(r["cause"] for r in rs)
    cause, share = stats.dominant_cause(tally)
    return dict(learners=len(rs), walking_fraction=len(ok) / max(len(rs), 1),
                mean_speed_mps=float(np.mean([r["mean_speed_mps"] for r in ok])) if ok else float("nan"),
                dominant_cause=cause, dominant_cause_share=share,
                causes="; ".join(f"{n}: {c}" for n, c in tally.items()))
  return results.on_grid(records, grid, walking)
