"""The same controller on C MuJoCo: the trusted reference for MJX, and the CPU path a user
would otherwise take (one instance per process, the physics in C, the controller jitted);
`walk_batch` walks any policy (a saved learner's greedy CMAC lookup) so, in float64.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import policies, robots, rollout, speed, terrain, walk


_DIVERGED = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
             int(mujoco.mjtWarning.mjWARN_BADQVEL))


def default_solver(m: mujoco.MjModel) -> mujoco.MjModel:
  """Sets MuJoCo's default solver settings on `m` (Newton 100 / line search 50, eulerdamp on)
  and returns it."""
  m.opt.iterations, m.opt.ls_iterations = 100, 50
  m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
  return m


def walk_c(inst: walk.Instance, duration: float, solver: str = "fast", timestep: float | None = None):
  """Walks one instance on C MuJoCo under the LIP heuristic.

  Args:
    solver: "fast" (the options of assets/scene.xml, as MJX uses them) or "default".
    timestep: the physics time step (s); None: the scene's.
  Returns:
    (metrics dict as in walk.run_heuristic, wall seconds of the loop).
  """
  inst.validate()
  if inst.perturbed:
    raise ValueError("walk_c walks undisturbed; a disturbed instance walks through walk_batch")
  robots.check_timestep(timestep)
  if solver not in ("fast", "default"):
    raise ValueError(f"solver must be 'fast' or 'default', got {solver!r}")
  p = robots.get_robot(*inst.variant)
  m = robots.build_model(p, timestep)
  c = rollout.controller_for(m)
  if solver == "default":
    default_solver(m)
  d = mujoco.MjData(m)
  g = robots.geometry(p)
  gains = jax.tree.map(jnp.float32, inst.gains())
  task = ctl.Task(*(jnp.float32(v) for v in (inst.swing_time, inst.step_length, inst.desired_speed,
                                              inst.initial_speed, float(inst.ankle_control))))
  pp = policies.lip_params(g, gains, task, jnp.asarray(inst.lip(), jnp.float32))
  bounds = jax.tree.map(lambda x: x[0], walk.make_bounds(p.dims, rollout.S1_BOUNDS, 1))
  dt = float(m.opt.timestep)

  @jax.jit
  def control(gs, qpos, qvel):
    gs, tau, ev = c.step(ctl.FOOT_X, g, gains, task, gs, qpos, qvel,
                         lambda o: policies.lip_foot_placement(pp, o), dt)
    return gs, tau, ev.touchdown, ev.step_length

  cause_fn = jax.jit(lambda q, v: c.cause(bounds, q, v))
  qpos, qvel = c.standing_start(g, task, gains)
  d.qpos[:], d.qvel[:] = np.asarray(qpos), np.asarray(qvel)
  gs = c.init_gait()
  n = int(round(duration / dt))
  x0 = x_last = float(d.qpos[0])
  walked, z_sum, steps, step_sum, code = 0, 0.0, 0, 0.0, 0
  t0 = time.perf_counter()
  for _ in range(n):
    gs, tau, td, sl = control(gs, d.qpos.astype(np.float32), d.qvel.astype(np.float32))
    if bool(td):
      steps, step_sum = steps + 1, step_sum + float(sl)
    d.ctrl[:] = np.asarray(tau)
    mujoco.mj_step(m, d)
    # The C engine resets a diverged simulation silently (time back to 0): treat it as a fall.
    code = int(cause_fn(d.qpos, d.qvel))
    if d.time < (walked + 0.5) * dt or d.warning.number[list(_DIVERGED)].any():
      code = rollout.C_DIVERGED
    if code:
      break
    walked += 1
    z_sum += d.qpos[c.Z] * dt
    x_last = float(d.qpos[0])
  wall = time.perf_counter() - t0
  walked_s = walked * dt
  dist = x_last - x0
  return dict(fell=code != 0, cause=rollout.cause_name(code), walked_s=walked_s, distance_m=dist,
              mean_speed_mps=dist / max(walked_s, 1e-9),
              mean_hip_height_m=z_sum / max(walked_s, 1e-9), steps=steps,
              mean_step_length_m=step_sum / max(steps, 1),
              **{n: v for n, v in inst.record().items() if n == "gain_law" or n in walk.PERTURB_DEFAULTS},
              robot=inst.robot, mass_scale=inst.mass_scale,
              length_scale=inst.length_scale, solver=solver, engine="c"), wall


def _wide(tree):
  """Floating leaves as float64 (call under jax.enable_x64), the rest as they are."""
  def one(x):
    x = np.asarray(x)
    return jnp.asarray(x, jnp.float64 if np.issubdtype(x.dtype, np.floating) else x.dtype)
  return jax.tree.map(one, tree)


def walk_batch(action: str, policy, pparams, insts, bounds, duration: float, record_every: int = 0,
               timestep: float | None = None, commands: speed.Command | None = None, scale_step: bool = False,
               max_strides: int = 0):
  """Instances walked side by side on C MuJoCo, each from its standing start under
  `policy(pparams[i], obs)` (as `rollout.simulate`'s, e.g. a learner's greedy CMAC lookup), or
  with `commands` under a schedule of ẋ_d as `speed.simulate` walks it: `policy(pparams[i],
  obs, ẋ_d)`, each stride at `speed.task_at` its ẋ_d.

  The controller, state machine, policy and failure check are the MJX walk's own functions,
  vmapped and jitted under JAX's x64 mode, so they compute in float64 on each instance's
  mujoco.MjData; C MuJoCo steps the same model and options in float64. The start posture is
  `controller.standing_start`'s, rounded to float32 as in the MJX walk, so both engines start
  alike. An instance stops at its failure.

  Args:
    action: FOOT_X or SWING_TIME (what the policy's value means).
    pparams: the policies' parameters, batched over the instances.
    bounds: (V_l, V_u, Z_l) of the failure region.
    timestep: the physics time step (s); None: the scene's.
    commands: one `speed.Command` per instance (batched), or None: the instances' own tasks.
    max_strides: strides the StrideLog holds (with `commands`).
  Returns:
    (metrics as `rollout.summarize`'s, Record series batched over the instances (up to the
    last failure) or None, seconds simulated, `speed.StrideLog` batched over the instances
    (numpy) with `commands`, else None).
  """
  robots.check_timestep(timestep)
  ps = [robots.get_robot(*i.validate().variant) for i in insts]
  if len({p.dims for p in ps}) > 1:
    raise ValueError("robot: planar and 3D robots cannot share a batch (their models differ in layout)")
  ground = terrain.of(insts)
  models = [robots.build_model(p, timestep, ground is not None) for p in ps]
  perturbed = any(i.perturbed for i in insts)
  for m, i in zip(models, insts):  # the slope as walk.build_batch's
    if i.slope:
      m.opt.gravity[:] = (-kin.G * np.sin(np.radians(i.slope)), 0.0, -kin.G * np.cos(np.radians(i.slope)))
  c = rollout.controller_for(models[0])
  datas = [mujoco.MjData(m) for m in models]
  dt, n = float(models[0].opt.timestep), len(insts)
  n_steps = int(round(duration / dt))
  every = min(record_every, n_steps)
  stack = lambda trees: jax.tree.map(lambda *xs: np.stack([np.asarray(x, np.float64) for x in xs]), *trees)
  # float64 on the host's CPU (on a GPU machine too): one small call per physics step.
  with jax.enable_x64(True), jax.default_device(jax.local_devices(backend="cpu")[0]):
    task = ctl.Task(*(np.asarray([float(getattr(i, f)) for i in insts]) for f in ctl.Task._fields))
    # No MJX model: C MuJoCo steps the instances' own MjModels.
    perturb = None
    if perturbed:
      perturb = rollout.Perturb(*(np.asarray([getattr(i, f) for i in insts], np.int32 if f in ("push_stride", "noise_seed")
                                             else np.float64)
                                  for f in ("push", "lateral_push", "push_phase", "push_stride", "sensor_noise", "noise_seed")),
                                ground=ground)
    env = rollout.Env(model=None, geom=stack([robots.geometry(p, xp=np) for p in ps]),
                      gains=stack([i.gains() for i in insts]), task=task,
                      bounds=walk.make_bounds(ps[0].dims, bounds, n, xp=np), perturb=perturb)
    env, pparams, cmd = _wide((env, pparams, commands))

    @jax.jit
    def control(env, pparams, cmd, gs, qpos, qvel, t, k, touchdowns):
      def one(env, pp, cmd, gs, q, v, t, touchdowns):
        true_q, true_v = q, v
        if env.perturb is not None:  # what the controller reads, as rollout.sim_step
          q, v = rollout.noisy(env.perturb, q, v, k)
        task, pol, row = env.task, (lambda o: policy(pp, o)), None
        if cmd is not None:  # as speed.simulate: the stride's ẋ_d is fixed at its start
          ev = c.events(env.geom, env.gains, env.task, gs, q, v, rollout.ground(env))
          cmd = speed.advance(cmd, ev.stride_start, t, 1)
          task, pol = speed.task_at(env.task, cmd.speed, scale_step), (lambda o: policy(pp, o, cmd.speed))
          row = (ev.stride_start, cmd.speed, ev.vpcom_speed)
        gs, tau, ev = c.step(action, env.geom, env.gains, task, gs, q, v, pol, dt, rollout.ground(env))
        push = (0.0, 0.0) if env.perturb is None else rollout.push_force(env.perturb, gs, touchdowns, dt)
        return gs, tau, ev.touchdown, ev.step_length, c.cause(env.bounds, true_q, true_v), cmd, row, push
      return jax.vmap(one)(env, pparams, cmd, gs, qpos, qvel, t, touchdowns)

    qpos0, qvel0 = jax.vmap(c.standing_start)(env.geom, env.task, env.gains)
    for d, q, v in zip(datas, np.asarray(qpos0, np.float64), np.asarray(qvel0, np.float64)):
      d.qpos[:], d.qvel[:] = q, v
    gs = _wide(jax.vmap(lambda _: c.init_gait())(jnp.arange(n)))
    alive, diverged, cause = np.ones(n, bool), np.zeros(n, bool), np.zeros(n, np.int32)
    walked, steps = np.zeros(n, np.int64), np.zeros(n, np.int64)
    x_start = np.asarray(qpos0[:, 0], np.float64)
    x_last, z_sum, step_sum, last_step = x_start.copy(), np.zeros(n), np.zeros(n), np.zeros(n)
    samples = []
    log = None if cmd is None else speed.StrideLog(*(np.full((n, max_strides), np.nan) for _ in range(4)),
                                                   np.zeros((n, max_strides), bool))
    logged = np.zeros(n, np.int64)
    for k in range(n_steps + 1):
      qpos, qvel = np.stack([d.qpos for d in datas]), np.stack([d.qvel for d in datas])
      t = np.asarray([d.time for d in datas])
      gs_next, tau, touchdown, step_length, code, cmd, row, push = control(env, pparams, cmd, gs, qpos, qvel, t, k,
                                                                           steps)
      if k:  # the state after step k - 1: as rollout.sim_step's failure check and metrics
        code = np.where(diverged, rollout.C_DIVERGED, np.asarray(code))
        cause = np.where(alive & (code != 0), code, cause)
        alive &= code == 0
        walked += alive
        x_last = np.where(alive, qpos[:, 0], x_last)
        z_sum += np.where(alive, qpos[:, c.Z] * dt, 0.0)
        if every and (k % every == 0 or not alive.any()):  # and where the last one fell
          samples.append(rollout.Record(
              time=t, qpos=qpos, qvel=qvel, state=np.asarray(jax.vmap(ctl.paper_state)(gs)),
              param=np.asarray(gs.param), step_length=last_step.copy(), alive=alive.copy()))
      if log is not None:  # a row per stride start, as speed.simulate's StrideLog
        for i in np.flatnonzero(np.asarray(row[0]) & (logged < max_strides)):
          for field, v in zip(log, (t[i], qpos[i, 0], row[1][i], row[2][i], alive[i])):
            field[i, logged[i]] = v
          logged[i] += 1
      if k == n_steps or not alive.any():
        break
      gs = gs_next
      counted = alive & np.asarray(touchdown)
      steps += counted
      step_sum += np.where(counted, np.asarray(step_length), 0.0)
      last_step = np.where(counted, np.asarray(step_length), last_step)
      tau = np.asarray(tau)
      push = np.stack([np.asarray(push[0]), np.asarray(push[1])], axis=1) * np.ones((n, 2))
      for i in np.flatnonzero(alive):
        datas[i].ctrl[:] = tau[i]
        datas[i].xfrc_applied[rollout.TORSO, :2] = push[i]
        if ground is not None:  # the ground's boxes around the hip, as rollout.sim_step's
          datas[i].mocap_pos[:] = terrain.window(ground.heights[i], ground.flat[i], datas[i].qpos[0])
        mujoco.mj_step(models[i], datas[i])
        # The C engine resets a diverged simulation silently (time back to 0): a failure.
        diverged[i] = datas[i].time < (k + 0.5) * dt or datas[i].warning.number[list(_DIVERGED)].any()
  metrics = rollout.Metrics(alive=alive, walked=walked, x_start=x_start, x_last=x_last, hip_z_time=z_sum,
                            steps=steps, step_sum=step_sum, last_step=last_step, cause=cause)
  rec = jax.tree.map(lambda *xs: np.stack(xs, axis=1), *samples) if every and samples else None
  return rollout.summarize(metrics, dt), rec, n_steps * dt, log
