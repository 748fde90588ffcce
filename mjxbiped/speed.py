"""A commanded walking speed ẋ_d that changes from stride to stride (paper §VI.C).

The myopic agent of eq. 7 judges each swing by the desired speed of its own stride, which "allows
the desired velocity ... to be varied for each step". A schedule fixes ẋ_d at each stride's start:

- drawn: every `every` strides a new value, uniform in [low, high], from the walker's key, the
  trial's number (and an evaluation trial's) and the change's number (seeds differ, a seed
  repeats, every trial is fresh);
- listed: `time:speed` pairs; ẋ_d is the speed of the last pair at or before the stride's start
  (time from the trial's start).

Written for one walker; a schedule is data (array leaves), so one batch may hold different ones.
`simulate` walks a batch under schedules and logs every stride for the tracking measures.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import rollout

MAX_PAIRS = 64  # listed pairs per schedule (padded), so schedules of one batch share a shape


@dataclasses.dataclass(frozen=True)
class Drawn:
  """A drawn schedule's settings (static: part of a learning run's config)."""

  low: float = 0.5  # m/s
  high: float = 0.9
  every: int = 4  # strides between changes
  # The desired step length in proportion to ẋ_d (the task's at its own desired speed), so the
  # stride period stays the constant-speed task's; False: the task's step length throughout.
  scale_step: bool = False

  def validate(self, bounds):
    check_speeds([self.low, self.high], bounds, "speed range")
    if not self.high > self.low:
      raise ValueError(f"speed range: high {self.high} must exceed low {self.low}")
    if not isinstance(self.every, int) or self.every < 1:
      raise ValueError(f"speed change interval must be a whole number of strides >= 1, got {self.every!r}")
    return self


class Schedule(NamedTuple):
  times: jax.Array  # (MAX_PAIRS,) listed change times (s), ascending from 0, padded with +inf
  speeds: jax.Array  # (MAX_PAIRS,)
  low: jax.Array  # drawn range (m/s)
  high: jax.Array
  every: jax.Array  # int32: strides between drawn changes; 0: the listed pairs


class Command(NamedTuple):
  schedule: Schedule
  key: jax.Array  # the drawn schedule's key, as raw data (uint32, like numpy, so batches move to the host)
  speed: jax.Array  # ẋ_d of the current stride
  strides: jax.Array  # strides begun in this trial


def drawn(d: Drawn) -> Schedule:
  f = jnp.float32
  return Schedule(jnp.full(MAX_PAIRS, jnp.inf, f), jnp.zeros(MAX_PAIRS, f), f(d.low), f(d.high), jnp.int32(d.every))


def listed(pairs) -> Schedule:
  """A schedule of validated `(time, speed)` pairs (`parse`)."""
  t, v = np.full(MAX_PAIRS, np.inf, np.float32), np.zeros(MAX_PAIRS, np.float32)
  t[:len(pairs)], v[:len(pairs)] = zip(*pairs)
  f = jnp.float32
  return Schedule(jnp.asarray(t), jnp.asarray(v), f(0.0), f(0.0), jnp.int32(0))


def command(schedule: Schedule, key) -> Command:
  """A command at its schedule's start; `key` a typed PRNG key."""
  return Command(schedule, jax.random.key_data(key), jnp.float32(0.0), jnp.int32(0))


def advance(cmd: Command, stride_start, time, trial, evaluation=0) -> Command:
  """The command after this physics step: a stride starting at `time` (s into trial `trial`)
  takes the schedule's speed. An evaluation trial (`evaluation` k > 0, learn's target
  "frozen") draws a schedule of its own, so a policy is judged on commands it did not learn on."""
  s = cmd.schedule
  change = cmd.strides // jnp.maximum(s.every, 1)
  key = jax.random.fold_in(jax.random.wrap_key_data(cmd.key), trial)
  key = jax.random.wrap_key_data(jnp.where(evaluation > 0, jax.random.key_data(jax.random.fold_in(key, evaluation)),
                                           jax.random.key_data(key)))  # k = 0: the trial's own draws
  key = jax.random.fold_in(key, change)
  drawn_v = jax.random.uniform(key, (), jnp.float32, s.low, s.high)
  listed_v = s.speeds[jnp.maximum(jnp.searchsorted(s.times, time, side="right") - 1, 0)]
  v = jnp.where(s.every > 0, drawn_v, listed_v)
  return cmd._replace(speed=jnp.where(stride_start, v, cmd.speed), strides=cmd.strides + stride_start)


def task_at(task: ctl.Task, v, scale_step: bool) -> ctl.Task:
  """The task of a stride commanded to ẋ_d = `v`: the stance ankle's eq. 4 takes `v`, and with
  `scale_step` the desired step length is the task's scaled by v / its desired speed."""
  step = task.step_length * v / task.desired_speed if scale_step else task.step_length
  return task._replace(desired_speed=v, step_length=step)


def restart(cmd: Command, where) -> Command:
  """Back to the schedule's start where `where` (a new trial)."""
  return cmd._replace(strides=jnp.where(where, 0, cmd.strides))


# -- schedules from text, refused before anything compiles --------------------------------------

# The evaluation schedules, 10 s per level (slow_fast, fast_slow), and a change every 2 s for
# 60 s to speeds drawn once, uniform in [0.5, 0.9] (numpy default_rng(19), rounded to 0.01).
NAMED = {
    "slow_fast": "0:0.5,10:0.6,20:0.7,30:0.8,40:0.9",
    "fast_slow": "0:0.9,10:0.8,20:0.7,30:0.6,40:0.5",
    "random": ("0:0.67,2:0.87,4:0.61,6:0.52,8:0.62,10:0.79,12:0.81,14:0.72,16:0.62,18:0.87,20:0.87,"
               "22:0.67,24:0.66,26:0.75,28:0.79,30:0.75,32:0.67,34:0.68,36:0.76,38:0.87,40:0.52,42:0.54,"
               "44:0.8,46:0.68,48:0.81,50:0.72,52:0.68,54:0.88,56:0.65,58:0.76"),
}
NAMED_SECONDS = {"slow_fast": 50.0, "fast_slow": 50.0, "random": 60.0}  # evaluation length


def check_speeds(speeds, bounds, what):
  v_low, v_high = bounds[0], bounds[1]
  for v in speeds:
    if not math.isfinite(v) or v <= 0:
      raise ValueError(f"{what}: speeds must be positive, got {v}")
    if not v_low < v < v_high:
      raise ValueError(f"{what}: speed {v} lies outside the failure bounds ({v_low}, {v_high}) m/s of eq. 3")


def parse(text: str, bounds) -> list[tuple[float, float]]:
  """`T:V,T:V,...` (times in s from 0, strictly increasing; speeds in m/s inside the failure
  bounds (V_l, V_u)), a name of `NAMED`, or a file holding such pairs (commas, spaces or
  lines apart; `#` starts a comment). A clear ValueError otherwise."""
  what = f"--speed-schedule {text!r}"
  text = NAMED.get(str(text).strip(), str(text))
  if text.replace(",", " ").split() and ":" not in text:
    path = pathlib.Path(text)
    if not path.is_file():
      raise ValueError(f"{what}: neither T:V pairs, a name ({', '.join(NAMED)}) nor a file")
    text = " ".join(line.split("#")[0] for line in path.read_text().splitlines())
  items = text.replace(",", " ").split()
  if not items:
    raise ValueError(f"{what}: empty schedule; expected T:V pairs, e.g. 0:0.5,10:0.9")
  pairs = []
  for item in items:
    t, sep, v = item.partition(":")
    try:
      pairs.append((float(t), float(v)))
    except ValueError:
      raise ValueError(f"{what}: cannot read {item!r}; expected T:V (time in s, speed in m/s)") from None
    if not sep:
      raise ValueError(f"{what}: cannot read {item!r}; expected T:V (time in s, speed in m/s)")
  times = [t for t, _ in pairs]
  if times[0] != 0 or not all(math.isfinite(t) for t in times):
    raise ValueError(f"{what}: the first time must be 0 (the command from the start) and all times finite")
  if any(b <= a for a, b in zip(times, times[1:])):
    raise ValueError(f"{what}: times must be strictly increasing, got {times}")
  if len(pairs) > MAX_PAIRS:
    raise ValueError(f"{what}: {len(pairs)} pairs; at most {MAX_PAIRS}")
  check_speeds([v for _, v in pairs], bounds, what)
  return pairs


# -- walking under a schedule, stride by stride ------------------------------------------------

class StrideLog(NamedTuple):
  """One row per stride start (NaN where unused): for stride k, ẋ′ is row k + 1's."""

  time: jax.Array  # (max_strides,) s
  hip_x: jax.Array  # hip x then (m)
  commanded: jax.Array  # ẋ_d the stride takes
  vpcom_before: jax.Array  # ẋ′ of the stride that ended here
  alive: jax.Array  # bool: not failed before this stride start


def simulate(action: str, policy: Callable, n_steps: int, max_strides: int, scale_step: bool = False):
  """A jitted batch walk under schedules: (env, policy params, commands) → (final Sim,
  StrideLog); `policy(params, obs, ẋ_d)` → swing parameter. Each stride walks `task_at` its
  ẋ_d. No restart: a walker that fails stays failed."""
  def one(env, pparams, cmd):
    nan = jnp.full(max_strides, jnp.nan, jnp.float32)
    log0 = StrideLog(nan, nan, nan, nan, jnp.zeros(max_strides, bool))

    def step(carry, _):
      sim, cmd, log, n = carry
      d = sim.data
      ev = ctl.events(env.geom, env.gains, env.task, sim.gait, d.qpos, d.qvel, rollout.ground(env))
      cmd = advance(cmd, ev.stride_start, d.time, 1)
      row = (d.time, d.qpos[0], cmd.speed, ev.vpcom_speed, sim.metrics.alive)
      j = jnp.minimum(n, max_strides - 1)
      put = ev.stride_start & (n < max_strides)
      log = StrideLog(*(c.at[j].set(jnp.where(put, v, c[j])) for c, v in zip(log, row)))
      sim = rollout.sim_step(action, lambda p, obs: policy(p, obs, cmd.speed),
                             env._replace(task=task_at(env.task, cmd.speed, scale_step)), pparams, sim)[0]
      return (sim, cmd, log, n + ev.stride_start), None

    sim = rollout.init(env)
    (sim, _, log, _), _ = jax.lax.scan(step, (sim, cmd, log0, jnp.int32(0)), None, length=n_steps)
    return sim, log

  def run(env, pparams, cmds):
    return jax.vmap(one, in_axes=(rollout.env_axes(env), 0, 0))(env, pparams, cmds)
  return jax.jit(run)


def strides(log: StrideLog) -> dict[str, np.ndarray]:
  """One walker's completed strides (host side): start time, commanded ẋ_d, achieved ẋ′ and
  mean hip speed (hip x travelled over the stride's duration). A stride is complete when the
  next one began before any failure."""
  t, x, c, vp, alive = (np.asarray(a) for a in log)
  n = int(np.sum(~np.isnan(t)))
  ok = alive[1:n]  # stride k complete: stride k + 1 began alive
  k = int(ok.sum()) if ok.all() else int(np.argmin(ok))
  return dict(time=t[:k], commanded=c[:k], vpcom=vp[1:k + 1], mean_speed=(x[1:k + 1] - x[:k]) / (t[1:k + 1] - t[:k]))


SETTLE_STRIDES = 3  # strides after a change of command left out of the tracking error


def settled(commanded: np.ndarray, settle: int = SETTLE_STRIDES) -> np.ndarray:
  """Mask of the strides at least `settle` strides after the latest change of command (the
  first stride counts as a change: the walk starts from its standing start)."""
  since = np.zeros(len(commanded), int)
  for k in range(1, len(commanded)):
    since[k] = 0 if commanded[k] != commanded[k - 1] else since[k - 1] + 1
  return since >= settle


def rms(achieved, commanded, mask) -> float:
  return float(np.sqrt(np.mean((achieved[mask] - commanded[mask]) ** 2))) if mask.any() else float("nan")
