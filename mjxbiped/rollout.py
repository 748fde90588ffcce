"""Physics steps → a walk: controller + MJX step + failure checks + metrics, as `lax.scan`.

Written for one instance (its `Env`); `simulate` vmaps it over a batch of environments and
policy parameters and jits the whole horizon.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjxbiped import controller as ctl
from mjxbiped import controller3d, terrain
from mjxbiped.robots import Geometry, model_axes


class Bounds(NamedTuple):
  """Failure region of eq. 3: hip speed outside [v_low, v_high] or hip height below z_low."""

  v_low: jax.Array
  v_high: jax.Array
  z_low: jax.Array


S1_BOUNDS = (-0.1, 1.3, 0.5)

# Why a walk ended: the failure bits of `controller.cause` and `controller3d.cause`, C MuJoCo's
# divergence (`reference`) and a learning trial cut short by its learner (`learn`, target "frozen").
C_DIVERGED, CUT = 64, 128
CAUSES = {ctl.V_LOW: "V_l", ctl.V_HIGH: "V_u", ctl.Z_LOW: "Z_l", ctl.NOT_FINITE: "non-finite",
          controller3d.ROLL: "roll", controller3d.LATERAL: "lateral speed", C_DIVERGED: "C diverged", CUT: "cut"}


def cause_name(code: int) -> str:
  """A cause's bits in words, e.g. "V_u", "V_u+Z_l"; "none" for a walk that did not end."""
  code = int(code)
  return "+".join(name for bit, name in CAUSES.items() if code & bit) or "none"


class Perturb(NamedTuple):
  """Disturbances of a walk (`walk.Instance`'s slope, push, sensor noise and uneven ground; the
  slope lives in the model's gravity, the ground's shape in its boxes): one horizontal
  push on the body, noise on the state the controller and the policy read, and the ground
  heights the feet's contact sensors measure against."""

  push: jax.Array  # impulse along +x (N s), given in one physics step ...
  lateral_push: jax.Array  # ... and along +y (a 3D robot's)
  push_phase: jax.Array  # at this fraction of the swing time into the stride ...
  push_stride: jax.Array  # ... that begins after this many touch-downs
  noise: jax.Array  # σ of Gaussian noise on every qpos entry read (m, rad); 10 σ on every qvel entry (per s)
  noise_seed: jax.Array  # the noise's draws: fold_in(key(noise_seed), physics step)
  ground: terrain.Ground | None = None  # the uneven ground (its boxes in the model), or the floor plane


class Env(NamedTuple):
  """What one walking instance is: its compiled model, the controller's geometry, gains and
  task, its failure bounds and its disturbances (None: none in the batch). Batched
  (`walk.build_batch`), every leaf carries a leading instance axis, except the model's static
  (numpy) fields."""

  model: mjx.Model
  geom: Geometry
  gains: ctl.Gains
  task: ctl.Task
  bounds: Bounds
  perturb: Perturb | None = None


def env_axes(env: Env) -> Env:
  """`in_axes` for a batched `Env`."""
  return Env(model_axes(env.model), 0, 0, 0, 0, None if env.perturb is None else 0)


TORSO = 1  # the body a push acts on (the first after the world, in every robot's tree)


def sensed(env: Env, data):
  """(qpos, qvel) as the controller reads them (`noisy` under `env.perturb`)."""
  if env.perturb is None:
    return data.qpos, data.qvel
  return noisy(env.perturb, data.qpos, data.qvel, jnp.round(data.time / env.model.opt.timestep).astype(jnp.int32))


def ground(env: Env):
  """The uneven ground's heights the controller's contact test reads, or None: the flat floor."""
  return None if env.perturb is None or env.perturb.ground is None else env.perturb.ground.heights


def noisy(p: Perturb, qpos, qvel, step):
  """`p`'s sensor noise added to (qpos, qvel) at physics step `step`: drawn afresh each step, in
  float32 and the same in every engine."""
  kq, kv = jax.random.split(jax.random.fold_in(jax.random.key(p.noise_seed), step))
  # float32 draws whatever the x64 mode: the C replay's (float64) controller reads the same noise
  nq, nv = jax.random.normal(kq, qpos.shape, jnp.float32), jax.random.normal(kv, qvel.shape, jnp.float32)
  return qpos + p.noise * nq.astype(qpos.dtype), qvel + 10.0 * p.noise * nv.astype(qvel.dtype)


def push_force(p: Perturb, gait, touchdowns, dt):
  """The force (x, y) on the body over this physics step: the push's impulse / dt in the step
  where the stride after `push_stride` touch-downs reaches `push_phase` of its swing time."""
  at = p.push_phase * gait.swing_time
  now = (~gait.handover & ~gait.fresh & (touchdowns == p.push_stride) & (gait.t >= at) & (gait.t - dt < at))
  return jnp.where(now, p.push / dt, 0.0), jnp.where(now, p.lateral_push / dt, 0.0)


class Metrics(NamedTuple):
  alive: jax.Array  # bool: not failed yet
  walked: jax.Array  # physics steps walked without failure (int: exact for 100 s)
  x_start: jax.Array
  x_last: jax.Array  # hip x at the last alive step
  hip_z_time: jax.Array  # ∫ hip z dt while alive
  steps: jax.Array  # touch-downs while alive
  step_sum: jax.Array  # Σ step length over those touch-downs
  last_step: jax.Array  # the latest of them
  cause: jax.Array  # why it failed (CAUSES' bits), 0 while alive


class Sim(NamedTuple):
  data: mjx.Data
  gait: ctl.GaitState
  metrics: Metrics
  qpos0: jax.Array  # the standing start, kept to restart from
  qvel0: jax.Array


class Record(NamedTuple):
  """What one sample of a recorded time series holds."""

  time: jax.Array
  qpos: jax.Array
  qvel: jax.Array
  state: jax.Array  # the paper's state-machine number (5–8)
  param: jax.Array  # swing parameter of the current stride
  step_length: jax.Array  # latest step length
  alive: jax.Array


def controller_for(model):
  """The controller of a model's layout (an `mjx.Model` or `mujoco.MjModel`): `controller` for
  the planar robots, `controller3d` for a free-floating body. Both have `step`, `events`,
  `standing_start`, `init_gait`, `failed` and `Z`, the hip height's qpos index."""
  return controller3d if int(model.jnt_type[0]) == mujoco.mjtJoint.mjJNT_FREE else ctl


def init(env: Env) -> Sim:
  return start(env.model, *controller_for(env.model).standing_start(env.geom, env.task, env.gains))


def start(model: mjx.Model, qpos, qvel) -> Sim:
  """A fresh walk from (qpos, qvel)."""
  data = mjx.make_data(model).replace(qpos=qpos, qvel=qvel)
  f = jnp.float32(0.0)
  metrics = Metrics(alive=jnp.bool_(True), walked=jnp.int32(0), x_start=qpos[0], x_last=qpos[0],
                    hip_z_time=f, steps=jnp.int32(0), step_sum=f, last_step=f, cause=jnp.int32(0))
  return Sim(data=data, gait=controller_for(model).init_gait(), metrics=metrics, qpos0=qpos, qvel0=qvel)


# MuJoCo's state: what mjx.step reads before writing (ctrl is set by every step's controller;
# applied forces and activations stay zero). Every other Data field is recomputed from these.
STATE = ("time", "qpos", "qvel", "qacc_warmstart")


def _reset_state(data: mjx.Data, fresh: mjx.Data, where) -> mjx.Data:
  return data.replace(**{f: jnp.where(where, getattr(fresh, f), getattr(data, f)) for f in STATE})


def restart(model: mjx.Model, sim: Sim, where, at=None) -> Sim:
  """`sim` put back at its standing start (or at the (qpos, qvel) `at`) where `where` holds.
  Only the physics state is selected: one select per Data field was about a tenth of a
  learner's kernels per step."""
  fresh = start(model, *((sim.qpos0, sim.qvel0) if at is None else at))
  pick = lambda a, b: jax.tree.map(lambda u, v: jnp.where(where, v, u), a, b)
  return sim._replace(data=_reset_state(sim.data, fresh.data, where), gait=pick(sim.gait, fresh.gait),
                      metrics=pick(sim.metrics, fresh.metrics))


def sim_step(action: str, policy: Callable, env: Env, pparams, sim: Sim, restart_diverged: bool = True):
  """Controller → mjx.step → failure check. Returns (sim, controller events, failed this step).

  `restart_diverged` (static): put a non-finite instance back at its start here; a caller that
  restarts every failed instance itself passes False (non-finite counts as failed).
  """
  d, model = sim.data, env.model
  dt = model.opt.timestep
  c = controller_for(model)
  with jax.named_scope("controller"):  # named scopes label the compiled kernels (bench/step_profile.py)
    gait, tau, events = c.step(action, env.geom, env.gains, env.task, sim.gait, *sensed(env, d),
                               lambda obs: policy(pparams, obs), dt, ground(env))
  if env.perturb is not None:
    fx, fy = push_force(env.perturb, gait, sim.metrics.steps, dt)
    d = d.replace(xfrc_applied=d.xfrc_applied.at[TORSO, 0].set(fx).at[TORSO, 1].set(fy))
  if ground(env) is not None:  # the ground's boxes around the hip (terrain.window)
    d = d.replace(mocap_pos=terrain.window(*env.perturb.ground, d.qpos[0], jnp))
  d = mjx.step(model, d.replace(ctrl=tau))
  with jax.named_scope("failure"):
    code = c.cause(env.bounds, d.qpos, d.qvel)
    fell = code != 0
  m = sim.metrics
  alive = m.alive & ~fell
  counted = m.alive & events.touchdown
  # A diverged instance is put back at its standing start, so NaN never reaches the metrics
  # or the solver's warm start; it stays failed.
  if restart_diverged:
    diverged = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)))
    d = _reset_state(d, start(model, sim.qpos0, sim.qvel0).data, diverged)
  with jax.named_scope("metrics"):
    m = Metrics(alive=alive, walked=m.walked + alive, x_start=m.x_start,
                x_last=jnp.where(alive, d.qpos[0], m.x_last),
                hip_z_time=m.hip_z_time + jnp.where(alive, d.qpos[c.Z] * dt, 0.0),
                steps=m.steps + counted, step_sum=m.step_sum + jnp.where(counted, events.step_length, 0.0),
                last_step=jnp.where(counted, events.step_length, m.last_step),
                cause=jnp.where(m.alive & fell, code, m.cause))
  return sim._replace(data=d, gait=gait, metrics=m), events, fell


def simulate(action: str, policy: Callable, n_steps: int, record_every: int = 0):
  """A jitted batch walk: (env, policy params) → results.

  Every argument of the returned function carries a leading batch axis (the env as built by
  `walk.build_batch`). Returns (final Sim, Record series or None); the series holds
  every `record_every`-th step when `record_every` > 0.
  """
  def one(env, pparams):
    step = lambda sim: sim_step(action, policy, env, pparams, sim)[0]
    sim = init(env)
    if not record_every:
      sim, _ = jax.lax.scan(lambda s, _: (step(s), None), sim, None, length=n_steps)
      return sim, None

    def sample(s, _):
      s = jax.lax.fori_loop(0, record_every, lambda _, x: step(x), s)
      d = s.data
      rec = Record(time=d.time, qpos=d.qpos, qvel=d.qvel, state=ctl.paper_state(s.gait),
                   param=s.gait.param, step_length=s.metrics.last_step,
                   alive=s.metrics.alive)
      return s, rec
    return jax.lax.scan(sample, sim, None, length=n_steps // record_every)

  def run(env, pparams):
    return jax.vmap(one, in_axes=(env_axes(env), 0))(env, pparams)
  return jax.jit(run)


def summarize(m: Metrics, dt: float) -> dict[str, Any]:
  """Per-instance walking metrics (numpy, host side); `dt` is the physics time step."""
  walked = np.asarray(m.walked, np.float64) * dt
  dist = np.asarray(m.x_last - m.x_start, np.float64)
  steps = np.asarray(m.steps)
  safe = np.maximum(walked, 1e-9)
  return dict(fell=~np.asarray(m.alive), walked_s=walked, distance_m=dist, mean_speed_mps=dist / safe,
              mean_hip_height_m=np.asarray(m.hip_z_time, np.float64) / safe, steps=steps,
              mean_step_length_m=np.asarray(m.step_sum, np.float64) / np.maximum(steps, 1),
              cause=np.asarray([cause_name(c) for c in np.ravel(m.cause)]).reshape(np.shape(m.cause)))
