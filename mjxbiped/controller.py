"""Sagittal-plane walking controller (paper §III, §V.A), written for one robot, pure JAX.

Stance leg: Virtual Model Control of hip height and body pitch (eq. 1) plus the stance-ankle
speed control of eq. 4–6. Swing leg: a Cartesian ankle trajectory (cubic lift, cubic
horizontal move to the end position, descent after T_swing) tracked by world-axis
spring-dampers through the swing-leg Jacobian. A support-phase state machine (paper states
5–8) detects touch-down from heel/toe contact and hands the load over to the new stance leg.
Once per stride, at the start of each single support, a policy supplies one swing parameter:
the swing-foot end x relative to the hip (`FOOT_X`, S1) or the swing time (`SWING_TIME`,
S2/S3, end position set by the desired step length).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from mjxbiped import kinematics as kin
from mjxbiped import terrain
from mjxbiped.robots import CONTACT_RADIUS, Gains, Geometry

FOOT_X = "foot_x"  # S1: learn the swing-foot end position, swing time fixed
SWING_TIME = "swing_time"  # S2/S3: learn the swing time, step length fixed
CONTACT_TOL = 1e-3  # m; a heel/toe sphere this close to the floor counts as touching
DESCENT_FLOOR = 0.05  # m below the sole: the descending swing target stops there
Z = 1  # qpos index of the hip height


class Task(NamedTuple):
  """Per-instance task settings (array leaves: they may differ across a batch)."""

  swing_time: jax.Array  # T_s when it is not the action (s)
  step_length: jax.Array  # desired step length when T_s is the action (m)
  desired_speed: jax.Array  # ẋ_d (m/s)
  initial_speed: jax.Array  # hip speed of the standing start (m/s)
  ankle_control: jax.Array  # 1.0: eq. 4–6 at the stance ankle; 0.0: limp ankle


class StrideObs(NamedTuple):
  """The learner's state at the start of a single support (paper §V.B.1)."""

  speed: jax.Array  # ẋ⁺, hip velocity
  x_ha: jax.Array  # x_ha⁺, stance (previous swing) ankle x minus hip x
  step: jax.Array  # l_step⁺, stance ankle x minus swing ankle x


class GaitState(NamedTuple):
  stance: jax.Array  # 0 right, 1 left: the leg carrying the body (the old one during hand-over)
  handover: jax.Array  # bool: double support after touch-down (paper states 7/8)
  fresh: jax.Array  # bool: no stride begun yet (the first step starts one)
  t: jax.Array  # time in the current phase (s)
  swing_x0: jax.Array  # swing-ankle x at stride start, in the trajectory frame
  swing_v0: jax.Array  # its x velocity then
  swing_z0: jax.Array  # its world height then
  x_end: jax.Array  # end of the horizontal cubic, in the trajectory frame
  swing_time: jax.Array  # T_swing of this stride
  param: jax.Array  # the policy's swing parameter of this stride
  com_passed: jax.Array  # bool: the COM has passed the stance ankle this stride
  vpcom_speed: jax.Array  # ẋ′: hip speed when it did (else the latest hip speed)


class Events(NamedTuple):
  stride_start: jax.Array  # bool: a single support begins; `obs` is valid
  obs: StrideObs
  touchdown: jax.Array  # bool: the swing foot landed; `step_length` is valid
  step_length: jax.Array
  vpcom_speed: jax.Array  # ẋ′ of the stride that just ended (valid with stride_start)
  crossed: jax.Array  # bool: the COM passes this stride's stance ankle now (ẋ′ = obs.speed)


# Why a walk ends (`cause`): one bit per bound of eq. 3, as several can trip in one step.
V_LOW, V_HIGH, Z_LOW, NOT_FINITE = 1, 2, 4, 8


def cause(bounds, qpos, qvel, z=Z):
  """Which failure bounds the state is past (bits; 0: none): hip speed below V_l or above V_u,
  hip height (qpos[z]) below Z_l (`rollout.Bounds`, eq. 3), or a state that is not finite."""
  finite = jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel))
  bit = lambda c, b: jnp.where(c, jnp.int32(b), jnp.int32(0))
  return (bit(qvel[0] < bounds.v_low, V_LOW) | bit(qvel[0] > bounds.v_high, V_HIGH)
          | bit(qpos[z] < bounds.z_low, Z_LOW) | bit(~finite, NOT_FINITE))


def failed(bounds, qpos, qvel):
  """In the failure region of eq. 3, or not finite (`cause` non-zero)."""
  return cause(bounds, qpos, qvel) != 0


def paper_state(gs: GaitState):
  """The paper's state-machine number: 5/6 right/left support, 7/8 right→left / left→right."""
  return jnp.where(gs.handover, 7, 5) + gs.stance


def init_gait() -> GaitState:
  f = jnp.float32(0.0)
  return GaitState(stance=jnp.int32(0), handover=jnp.bool_(False), fresh=jnp.bool_(True), t=f,
                   swing_x0=f, swing_v0=f, swing_z0=f, x_end=f, swing_time=jnp.float32(1.0), param=f,
                   com_passed=jnp.bool_(False), vpcom_speed=f)


def standing_start(g: Geometry, task: Task, gains: Gains | None = None):
  """(qpos, qvel) of the standing posture: feet together under the hip at the desired height,
  hip moving forward at the initial speed with both feet still on the floor. (`gains`: unused;
  `controller3d.standing_start`'s sideways sway needs them.)"""
  reach = g.hip_height - g.ankle_height
  a_t = jnp.arccos((g.thigh**2 + reach**2 - g.shin**2) / (2 * g.thigh * reach))
  a_s = jnp.arccos((g.shin**2 + reach**2 - g.thigh**2) / (2 * g.shin * reach))
  leg = jnp.stack([-a_t, a_t + a_s, -a_s])
  qpos = jnp.concatenate([jnp.stack([0.0, g.hip_height, 0.0]), leg, leg])
  j = kin.stance_jacobian(g, jnp.float32(0.0), leg)
  leg_rate = jnp.linalg.solve(j, jnp.stack([task.initial_speed, 0.0, 0.0]))
  qvel = jnp.concatenate([jnp.stack([task.initial_speed, 0.0, 0.0]), leg_rate, leg_rate])
  return qpos.astype(jnp.float32), qvel.astype(jnp.float32)


def _cubic(p0, v0, p1, duration, t):
  """Hermite cubic from (p0, v0) to (p1, 0) over [0, duration]; holds p1 after. (pos, vel)."""
  u = jnp.clip(t / duration, 0.0, 1.0)
  m0 = v0 * duration
  pos = (2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * m0 + (-2 * u**3 + 3 * u**2) * p1
  vel = ((6 * u**2 - 6 * u) * p0 + (3 * u**2 - 4 * u + 1) * m0 + (-6 * u**2 + 6 * u) * p1) / duration
  return pos, jnp.where(t < duration, vel, 0.0)


def _pick(i, pair):
  return jax.tree.map(lambda a, b: jnp.where(i == 0, a, b), *pair)


def transitions(gains, gs: GaitState, contact):
  """The support phases' transitions at this step, from the feet's (right, left) floor contact:
  (single support, the swing foot touches down, a stride (single support) begins, the stance
  leg after this step). Touch-down needs T_swing elapsed; the hand-over lasts `gains.handover`."""
  st, sw = gs.stance, 1 - gs.stance
  single = ~gs.handover & ~gs.fresh
  touchdown = single & (gs.t >= gs.swing_time) & jnp.where(sw == 0, contact[0], contact[1])
  handed_over = gs.handover & (gs.t >= gains.handover)
  return single, touchdown, gs.fresh | handed_over, jnp.where(handed_over, sw, st)


def clearance(ground, x, z):
  """Heights of contact points (at x, z) above the ground: z on the flat floor (`ground` None),
  else above the uneven ground's planks of heights `ground` (`terrain.height_at`), as the feet's
  heel and toe contact sensors report it."""
  return z if ground is None else z - terrain.height_at(ground, x, jnp)


def step(action: str, g: Geometry, gains: Gains, task: Task, gs: GaitState, qpos, qvel,
         policy: Callable[[StrideObs], jax.Array], dt: float, ground=None):
  """One control step: state machine, then torques.

  Args:
    action: FOOT_X or SWING_TIME (static): what the policy's parameter means.
    policy: StrideObs → swing parameter; its value is used only where a stride begins.
    dt: the physics time step (the phase clock advances by it).
    ground: the uneven ground's plank heights (`rollout.ground`), or None: the flat floor.
  Returns:
    (gait state after this step, actuator torques (6,), Events of this step).
  """
  (right, left), (right_d, left_d) = jax.jvp(lambda q: kin.legs(g, q), (qpos,), (qvel,))
  legs, legs_d = (right, left), (right_d, left_d)
  hip_x, speed = qpos[0], qvel[0]
  contact = [jnp.min(clearance(ground, jnp.stack([l.heel[0], l.toe[0]]), jnp.stack([l.heel[1], l.toe[1]])))
             <= CONTACT_RADIUS + CONTACT_TOL for l in legs]
  ankle_x = [l.ankle[0] for l in legs]

  # -- state machine ---------------------------------------------------------------------
  st, sw = gs.stance, 1 - gs.stance
  single, touchdown, stride_start, new_st = transitions(gains, gs, contact)
  step_length = _pick(sw, ankle_x) - _pick(st, ankle_x)

  com_x = kin.com(g, qpos)[0]
  passing = single & ~gs.com_passed & (com_x >= _pick(st, ankle_x))
  vpcom = jnp.where(passing | ~gs.com_passed, speed, gs.vpcom_speed)

  new_sw = 1 - new_st
  stance_leg, swing_leg, swing_leg_d = _pick(new_st, legs), _pick(new_sw, legs), _pick(new_sw, legs_d)
  obs = StrideObs(speed=speed, x_ha=stance_leg.ankle[0] - hip_x,
                  step=stance_leg.ankle[0] - swing_leg.ankle[0])
  param = policy(obs)
  hip_rel = action == FOOT_X
  ref_x, ref_v = (hip_x, speed) if hip_rel else (0.0, 0.0)
  if hip_rel:
    x_end, t_swing = param, task.swing_time
  else:
    x_end, t_swing = stance_leg.ankle[0] + task.step_length, param

  begun = GaitState(
      stance=new_st, handover=jnp.bool_(False), fresh=jnp.bool_(False), t=jnp.float32(0.0),
      swing_x0=swing_leg.ankle[0] - ref_x, swing_v0=swing_leg_d.ankle[0] - ref_v,
      swing_z0=swing_leg.ankle[1], x_end=jnp.asarray(x_end, jnp.float32),
      swing_time=jnp.asarray(t_swing, jnp.float32), param=jnp.asarray(param, jnp.float32),
      com_passed=com_x >= stance_leg.ankle[0], vpcom_speed=speed)
  going = gs._replace(handover=gs.handover | touchdown, t=jnp.where(touchdown, 0.0, gs.t),
                      com_passed=gs.com_passed | passing, vpcom_speed=vpcom)
  gs_now = jax.tree.map(lambda a, b: jnp.where(stride_start, a, b), begun, going)
  events = Events(stride_start=stride_start, obs=obs, touchdown=touchdown, step_length=step_length,
                  vpcom_speed=vpcom, crossed=passing | (stride_start & begun.com_passed))

  # -- torques ---------------------------------------------------------------------------
  tau = _torques(g, gains, task, gs_now, qpos, qvel, legs, legs_d, hip_rel)
  return gs_now._replace(t=gs_now.t + dt), tau, events


def events(g: Geometry, gains: Gains, task: Task, gs: GaitState, qpos, qvel, ground=None) -> Events:
  """The Events that `step` raises at this state, before a policy is asked: a learner reads
  the stride observation here, picks its action once and hands `step` that value (XLA drops
  the torques computed here, and shares the kinematics with `step`'s)."""
  return step(FOOT_X, g, gains, task, gs, qpos, qvel, lambda obs: jnp.float32(0.0), 0.0, ground)[2]


def ankle_torque(g, gains, task, speed):
  """The stance ankle's local speed control, eq. 4 bounded by eq. 5–6 (0 with a limp ankle)."""
  mg = g.total_mass * kin.G
  return task.ankle_control * jnp.clip(
      gains.b_ankle * (speed - task.desired_speed), -gains.k_heel * mg * g.heel, gains.k_toe * mg * g.toe)


def swing_height(g, gains, gs, ramp=None):
  """(z, ż) of the swing ankle's target: a cubic lift from its height at stride start to l_lh
  above the sole's standing height over [0, t1]; after T_swing a descent at v_descend, down to
  DESCENT_FLOOR below the floor at most, until contact. With `ramp` (s) the descent speeds up
  to v_descend over that time instead of at once (the 3D robot: a step in the target's speed
  jolts the body about all three axes)."""
  top = g.ankle_height + gains.lift
  u = jnp.clip(gs.t / gains.t_lift, 0.0, 1.0)
  z_up = gs.swing_z0 + (top - gs.swing_z0) * (3 * u**2 - 2 * u**3)
  vz_up = jnp.where(gs.t < gains.t_lift, (top - gs.swing_z0) * (6 * u - 6 * u**2) / gains.t_lift, 0.0)
  late = gs.t - gs.swing_time
  if ramp is None:
    drop, speed = gains.v_descend * late, gains.v_descend
  else:
    early = late < ramp
    drop = gains.v_descend * jnp.where(early, late**2 / (2 * ramp), late - ramp / 2)
    speed = gains.v_descend * jnp.where(early, late / ramp, 1.0)
  z_down = jnp.maximum(top - drop, g.ankle_height - DESCENT_FLOOR)
  descending = late > 0
  z_des = jnp.where(descending, z_down, z_up)
  vz_des = jnp.where(descending, jnp.where(z_down > g.ankle_height - DESCENT_FLOOR, -speed, 0.0), vz_up)
  return z_des, vz_des


def _torques(g, gains, task, gs, qpos, qvel, legs, legs_d, hip_rel):
  z, pitch, speed = qpos[1], qpos[2], qvel[0]
  q_legs = (qpos[3:6], qpos[6:9])
  leg_mass = g.masses[1] + g.masses[2] + g.masses[3]

  # Stance: virtual spring-dampers on hip height and body pitch; f_x chosen so that the
  # ankle torque of Jᵀf is the local speed control of eq. 4–6. The stance leg's own link
  # gravity is compensated on top (bounding the sum instead made M2 over-speed within 1 s).
  f_z = gains.k_z * (g.hip_height - z) - gains.b_z * qvel[1] + (g.total_mass - leg_mass) * kin.G
  m_pitch = -gains.k_pitch * pitch - gains.b_pitch * qvel[2]
  tau_ankle = ankle_torque(g, gains, task, speed)

  def stance(i):
    leg, leg_d, ql = legs[i], legs_d[i], q_legs[i]
    j = kin.stance_jacobian(g, leg.foot_angle, ql)  # rows x, z, pitch; cols hip, knee, ankle
    jxa = j[0, 2]
    jxa = jnp.where(jnp.abs(jxa) < 1e-3, jnp.where(jxa < 0, -1e-3, 1e-3), jxa)
    f_x = (tau_ankle - j[1, 2] * f_z - j[2, 2] * m_pitch) / jxa
    tau = j.T @ jnp.stack([f_x, f_z, m_pitch]) + kin.stance_gravity(g, leg.foot_angle, ql)
    flat = -gains.k_foot * leg.foot_angle - gains.b_foot * leg_d.foot_angle
    return tau, flat

  # Swing: cubic lift to l_lh over [0, t1]; horizontal cubic from the foot's actual position
  # and velocity to x_end over [0, T_s]; after T_s descend at v_descend until contact.
  def swing(i):
    leg, leg_d, ql = legs[i], legs_d[i], q_legs[i]
    ref_x, ref_v = (qpos[0], speed) if hip_rel else (0.0, 0.0)
    x_des, vx_des = _cubic(gs.swing_x0, gs.swing_v0, gs.x_end, gs.swing_time, gs.t)
    z_des, vz_des = swing_height(g, gains, gs)
    err = jnp.stack([ref_x + x_des - leg.ankle[0], z_des - leg.ankle[1]])
    err_d = jnp.stack([ref_v + vx_des - leg_d.ankle[0], vz_des - leg_d.ankle[1]])
    force = gains.k_swing * err + gains.b_swing * err_d
    grav = kin.swing_gravity(g, pitch, ql)
    hk = kin.swing_jacobian(g, pitch, ql).T @ force + grav[:2]
    flat = -gains.k_foot * leg.foot_angle - gains.b_foot * leg_d.foot_angle + grav[2]
    return jnp.concatenate([hk, flat[None]])

  st_tau = [stance(i) for i in (0, 1)]
  sw_tau = [swing(i) for i in (0, 1)]
  st = gs.stance
  w = jnp.clip(gs.t / gains.handover, 0.0, 1.0)  # share of the load on the new stance leg

  def leg_torque(i):
    (vmc, flat), swing_i = st_tau[i], sw_tau[i]
    foot_pd = jnp.stack([0.0, 0.0, flat])
    # Single support: the stance hip also cancels the swing hip's reaction on the body.
    stance_i = vmc + foot_pd - gains.cancel_swing_hip * jnp.stack([sw_tau[1 - i][0], 0.0, 0.0])
    # Hand-over: both legs under VMC, the load moving from the old stance leg to the new one.
    share = jnp.where(i == st, 1.0 - w, w)
    return jnp.where(gs.handover, share * vmc + foot_pd, jnp.where(i == st, stance_i, swing_i))

  return jnp.concatenate([leg_torque(0), leg_torque(1)])
