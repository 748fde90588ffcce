"""The same controller on C MuJoCo: the trusted reference for MJX, and the CPU path a user
would otherwise take (one instance per process, the physics in C, the controller jitted).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import policies, robots, rollout
from mjxbiped.walk import Instance


_DIVERGED = (int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
             int(mujoco.mjtWarning.mjWARN_BADQVEL))


def default_solver(m: mujoco.MjModel) -> mujoco.MjModel:
  """Sets MuJoCo's default solver settings on `m` (Newton 100 / line search 50, eulerdamp on)
  and returns it."""
  m.opt.iterations, m.opt.ls_iterations = 100, 50
  m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
  return m


def walk_c(inst: Instance, duration: float, solver: str = "fast", timestep: float | None = None):
  """Walks one instance on C MuJoCo under the LIP heuristic.

  Args:
    solver: "fast" (the options of assets/scene.xml, as MJX uses them) or "default".
    timestep: the physics time step (s); None: the scene's.
  Returns:
    (metrics dict as in walk.run_heuristic, wall seconds of the loop).
  """
  inst.validate()
  robots.check_timestep(timestep)
  if solver not in ("fast", "default"):
    raise ValueError(f"solver must be 'fast' or 'default', got {solver!r}")
  p = robots.get_robot(inst.robot, inst.mass_scale, inst.length_scale)
  m = robots.build_model(p, timestep)
  if solver == "default":
    default_solver(m)
  d = mujoco.MjData(m)
  g = robots.geometry(p)
  gains = jax.tree.map(jnp.float32, inst.gains())
  task = ctl.Task(*(jnp.float32(v) for v in (inst.swing_time, inst.step_length, inst.desired_speed,
                                              inst.initial_speed, float(inst.ankle_control))))
  pp = policies.lip_params(g, gains, task, jnp.asarray(policies.LIP_COEFFS[inst.robot], jnp.float32))
  bounds = rollout.Bounds(*(jnp.float32(v) for v in rollout.S1_BOUNDS))
  dt = float(m.opt.timestep)

  @jax.jit
  def control(gs, qpos, qvel):
    gs, tau, ev = ctl.step(ctl.FOOT_X, g, gains, task, gs, qpos, qvel,
                           lambda o: policies.lip_foot_placement(pp, o), dt)
    return gs, tau, ev.touchdown, ev.step_length

  fell_fn = jax.jit(lambda q, v: rollout.failed(bounds, q, v))
  qpos, qvel = ctl.standing_start(g, task)
  d.qpos[:], d.qvel[:] = np.asarray(qpos), np.asarray(qvel)
  gs = ctl.init_gait()
  n = int(round(duration / dt))
  x0 = x_last = float(d.qpos[0])
  walked, z_sum, steps, step_sum, fell = 0, 0.0, 0, 0.0, False
  t0 = time.perf_counter()
  for _ in range(n):
    gs, tau, td, sl = control(gs, d.qpos.astype(np.float32), d.qvel.astype(np.float32))
    if bool(td):
      steps, step_sum = steps + 1, step_sum + float(sl)
    d.ctrl[:] = np.asarray(tau)
    mujoco.mj_step(m, d)
    # The C engine resets a diverged simulation silently (time back to 0): treat it as a fall.
    if bool(fell_fn(d.qpos, d.qvel)) or d.time < (walked + 0.5) * dt or d.warning.number[list(_DIVERGED)].any():
      fell = True
      break
    walked += 1
    z_sum += d.qpos[1] * dt
    x_last = float(d.qpos[0])
  wall = time.perf_counter() - t0
  walked_s = walked * dt
  dist = x_last - x0
  return dict(fell=fell, walked_s=walked_s, distance_m=dist, mean_speed_mps=dist / max(walked_s, 1e-9),
              mean_hip_height_m=z_sum / max(walked_s, 1e-9), steps=steps,
              mean_step_length_m=step_sum / max(steps, 1), robot=inst.robot, mass_scale=inst.mass_scale,
              length_scale=inst.length_scale, solver=solver, engine="c"), wall
