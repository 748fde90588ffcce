"""The walking controller of the 3D biped: paper §III's architecture in its three planes.

The motion is projected onto the sagittal, frontal and transverse planes; each plane's task is
split between the stance leg (virtual components on the body, eq. 1 through the stance leg's
Jacobian) and the swing leg (its foot's target):

* sagittal (`controller`, §V.A): hip height and body pitch by virtual spring-dampers, the stance
  ankle's pitch speed control of eq. 4–6, and the swing foot's forward end position (S1) or
  swing time (S2/S3), the learned parameter;
* frontal: body roll by a virtual rotational spring-damper, held by the stance hip roll;
  lateral balance by the swing foot's lateral end position (the frontal swing parameter: the
  LIP formula of `policies.lateral_placement`, or that plus a policy's correction); the stance ankle roll as a
  local lateral control within the foot's width, as eq. 4–6 across the foot. Two plans
  (`Gains3D.capture_plan`): the stride plan fixes the end position at stride start from the
  LIP's predicted touch-down state; the capture plan re-aims it every control step at the
  instantaneous capture point y + ẏ/ω plus a margin (the extrapolated centre of mass rule of
  Hof et al.), while the stance ankle roll moves the centre of pressure toward the DCM. A swing
  time chosen each stride (S2, S3) needs the second: the stride plan's prediction drifts over a
  long single support, and its margin assumes the next stride as long as this one;
* transverse: body yaw by a virtual rotational spring-damper, held by the stance hip yaw; the
  swing hip yaw keeps the swing foot pointing forward.

The stance leg's six joints take the body wrench (f_x, f_y, f_z, m_roll, m_pitch, m_yaw) of
all three planes through its 6 × 6 Jacobian, with f_x and f_y chosen so that the ankle pitch
and roll torques are the two local controls (the planar controller's choice of f_x, in 3D).
The support-phase state machine is the planar one (`controller.transitions`), touch-down
detected from the four corner contacts. A policy gives, once per stride, the sagittal swing
parameter, and may give a correction to the lateral end position beside it.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import kinematics3d as k3
from mjxbiped import policies
from mjxbiped.robots import CONTACT_RADIUS
from mjxbiped.robots3d import Gains3D, Geometry3D

Z = 2  # qpos index of the hip centre's height
LATERAL_RANGE = (0.0, 0.30)  # m; the swing ankle's lateral end position, outward from the hip centre
MIN_FOOT_GAP = 0.02  # m; the swing foot's target keeps the feet at least this far apart


class Bounds3D(NamedTuple):
  """Failure region: eq. 3's (hip speed outside [v_low, v_high], hip height below z_low), and the
  frontal plane's: |body roll| above `roll`, |lateral hip speed| above `lateral_speed`."""

  v_low: jax.Array
  v_high: jax.Array
  z_low: jax.Array
  roll: jax.Array
  lateral_speed: jax.Array


FRONTAL_BOUNDS = (0.35, 0.8)  # rad, m/s: 20° of body roll; a lateral speed of about twice the walk's sway


class StrideObs3D(NamedTuple):
  """The learners' state at the start of a single support: the sagittal one (paper §V.B.1) and the
  frontal one, mirrored so that a positive value points to the swing leg's side."""

  speed: jax.Array  # ẋ⁺
  x_ha: jax.Array  # x_ha⁺: stance ankle x − hip x
  step: jax.Array  # l_step⁺: stance ankle x − swing ankle x
  lateral_speed: jax.Array  # ẏ⁺ toward the swing side
  lateral_offset: jax.Array  # hip centre − stance ankle, along y toward the swing side


class GaitState3D(NamedTuple):
  """`controller.GaitState`'s fields (the sagittal plane and the phases), and the frontal swing's."""

  stance: jax.Array
  handover: jax.Array
  fresh: jax.Array
  t: jax.Array
  swing_x0: jax.Array
  swing_v0: jax.Array
  swing_z0: jax.Array
  x_end: jax.Array
  swing_time: jax.Array
  param: jax.Array
  com_passed: jax.Array
  vpcom_speed: jax.Array
  swing_y0: jax.Array  # swing ankle − hip centre along y at stride start, outward
  swing_vy0: jax.Array  # its rate then
  y_end: jax.Array  # the lateral end position, outward from the hip centre (capture plan: its margin outside the capture point)


def init_gait() -> GaitState3D:
  f = jnp.float32(0.0)
  return GaitState3D(*ctl.init_gait(), swing_y0=f, swing_vy0=f, y_end=f)


def start_sway(g: Geometry3D, gains: Gains3D, task: ctl.Task):
  """The lateral hip speed of the standing start, toward the first stance foot (the right one):
  the linear inverted pendulum's in a periodic gait of half step width w/2 and stride time T,
  (w/2) ω tanh(ωT/2), so the first stride's sway is a steady one rather than a fall sideways
  off the stance foot from feet set a hip spacing apart."""
  omega, period = kin.lip_omega(g.hip_height), policies.horizon(gains, task.swing_time)
  return g.step_width / 2 * omega * jnp.tanh(omega * period / 2)


def standing_start(g: Geometry3D, task: ctl.Task, gains: Gains3D):
  """(qpos, qvel): the planar standing start (`controller.standing_start`) with the feet under
  their hips, the body level and heading along x, swaying toward the right foot (`start_sway`)."""
  q, v = ctl.standing_start(g, task)
  z = jnp.zeros(1, jnp.float32)
  leg = lambda a: jnp.concatenate([z, z, a, z])
  qpos = jnp.concatenate([jnp.stack([0.0, 0.0, q[1]]), jnp.asarray([1.0, 0.0, 0.0, 0.0]), leg(q[3:6]), leg(q[6:9])])
  sway = -start_sway(g, gains, task)
  # The legs turn about the ankle rolls, feet flat on the floor, the body level.
  turn = (-sway / (g.hip_height - g.ankle_height))[None]
  rate = lambda a: jnp.concatenate([z, turn, a, -turn])
  qvel = jnp.concatenate([jnp.stack([v[0], sway, v[1]]), jnp.zeros(3), rate(v[3:6]), rate(v[6:9])])
  return qpos.astype(jnp.float32), qvel.astype(jnp.float32)


def body_state(qpos, qvel):
  """(rotation matrix, (roll, pitch, yaw), angular velocity in world axes) of the body."""
  r = k3.quat_mat(qpos[3:7])
  return r, k3.rpy(r), r @ qvel[3:6]


# The frontal plane's failure bits, beside eq. 3's (controller.cause).
ROLL, LATERAL = 16, 32
SAGITTAL_BITS = ctl.V_LOW | ctl.V_HIGH | ctl.Z_LOW | ctl.NOT_FINITE
FRONTAL_BITS = ROLL | LATERAL | ctl.NOT_FINITE


def cause(bounds: Bounds3D, qpos, qvel):
  """`controller.cause` of the sagittal bounds, and body roll or lateral speed past the frontal
  plane's."""
  roll = k3.rpy(k3.quat_mat(qpos[3:7]))[0]
  bit = lambda c, b: jnp.where(c, jnp.int32(b), jnp.int32(0))
  return (ctl.cause(bounds, qpos, qvel, Z) | bit(jnp.abs(roll) > bounds.roll, ROLL)
          | bit(jnp.abs(qvel[1]) > bounds.lateral_speed, LATERAL))


def failed_planes(bounds: Bounds3D, qpos, qvel):
  """(sagittal failure: eq. 3's bounds, frontal failure: roll or lateral speed); a state that is
  not finite fails both."""
  c = cause(bounds, qpos, qvel)
  return (c & SAGITTAL_BITS) != 0, (c & FRONTAL_BITS) != 0


def failed(bounds: Bounds3D, qpos, qvel):
  return cause(bounds, qpos, qvel) != 0


def _pick(i, pair):
  return jax.tree.map(lambda a, b: jnp.where(i == 0, a, b), *pair)


def _side(leg):
  """−1 for the right leg (0), +1 for the left (1)."""
  return 2.0 * leg - 1.0


def step(action: str, g: Geometry3D, gains: Gains3D, task: ctl.Task, gs: GaitState3D, qpos, qvel,
         policy: Callable[[StrideObs3D], tuple], dt: float, ground=None):
  """One control step: state machine, then torques (12,), as `controller.step` (`ground` too).

  `policy`: StrideObs3D → the sagittal swing parameter, where the frontal plane's LIP formula
  (`policies.lateral_placement`) places the foot sideways, or a tuple (sagittal parameter, an
  outward correction to the formula's lateral end position); used only where a stride begins.
  """
  legs, legs_d = jax.jvp(lambda q: k3.legs(g, q), (qpos,), (k3.qpos_rate(qpos, qvel),))
  hip, vel = qpos[:3], qvel[:3]
  contact = [jnp.min(ctl.clearance(ground, l.corners[:, 0], l.corners[:, 2])) <= CONTACT_RADIUS + ctl.CONTACT_TOL
             for l in legs]
  ankle_x = [l.ankle[0] for l in legs]

  # -- state machine (the planar one) --------------------------------------------------
  st, sw = gs.stance, 1 - gs.stance
  single, touchdown, stride_start, new_st = ctl.transitions(gains, gs, contact)
  step_length = _pick(sw, ankle_x) - _pick(st, ankle_x)

  com_x = k3.com(g, qpos)[0]
  passing = single & ~gs.com_passed & (com_x >= _pick(st, ankle_x))
  vpcom = jnp.where(passing | ~gs.com_passed, vel[0], gs.vpcom_speed)

  new_sw = 1 - new_st
  out = _side(new_sw)  # +1: the swing leg is the left one, outward is +y
  stance_leg, swing_leg, swing_leg_d = _pick(new_st, legs), _pick(new_sw, legs), _pick(new_sw, legs_d)
  obs = StrideObs3D(speed=vel[0], x_ha=stance_leg.ankle[0] - hip[0], step=stance_leg.ankle[0] - swing_leg.ankle[0],
                    lateral_speed=out * vel[1], lateral_offset=out * (hip[1] - stance_leg.ankle[1]))
  param = policy(obs)
  hip_rel = action == ctl.FOOT_X
  t_swing = task.swing_time if hip_rel else param
  correction = 0.0
  if isinstance(param, tuple):  # static: the policy corrects the frontal formula's placement too
    param, correction = param
  lateral = policies.lateral_placement(policies.lateral_params(g, gains, t_swing), obs) + correction
  # The capture plan keeps only its margin here (b of the task's swing time: the next stride's is
  # not known yet) and aims the foot in `_torques`.
  margin = policies.lateral_params(g, gains, task.swing_time).offset + correction
  lateral = jnp.where(gains.capture_plan > 0, margin, _reachable(g, lateral, out, stance_leg.ankle[1] - hip[1]))
  ref_x, ref_v = (hip[0], vel[0]) if hip_rel else (0.0, 0.0)
  x_end = param if hip_rel else stance_leg.ankle[0] + task.step_length

  f32 = lambda v: jnp.asarray(v, jnp.float32)
  begun = GaitState3D(
      stance=new_st, handover=jnp.bool_(False), fresh=jnp.bool_(False), t=jnp.float32(0.0),
      swing_x0=swing_leg.ankle[0] - ref_x, swing_v0=swing_leg_d.ankle[0] - ref_v, swing_z0=swing_leg.ankle[2],
      x_end=f32(x_end), swing_time=f32(t_swing), param=f32(param),
      com_passed=com_x >= stance_leg.ankle[0], vpcom_speed=vel[0],
      swing_y0=out * (swing_leg.ankle[1] - hip[1]), swing_vy0=out * (swing_leg_d.ankle[1] - vel[1]),
      y_end=f32(lateral))
  going = gs._replace(handover=gs.handover | touchdown, t=jnp.where(touchdown, 0.0, gs.t),
                      com_passed=gs.com_passed | passing, vpcom_speed=vpcom)
  gs_now = jax.tree.map(lambda a, b: jnp.where(stride_start, a, b), begun, going)
  events = ctl.Events(stride_start=stride_start, obs=obs, touchdown=touchdown, step_length=step_length,
                      vpcom_speed=vpcom, crossed=passing | (stride_start & begun.com_passed))

  tau = _torques(g, gains, task, gs_now, qpos, qvel, legs, legs_d, hip_rel)
  return gs_now._replace(t=gs_now.t + dt), tau, events


def events(g: Geometry3D, gains: Gains3D, task: ctl.Task, gs: GaitState3D, qpos, qvel, ground=None) -> ctl.Events:
  """The Events `step` raises at this state, before a policy is asked (`controller.events`)."""
  zero = lambda obs: (jnp.float32(0.0), jnp.float32(0.0))
  return step(ctl.FOOT_X, g, gains, task, gs, qpos, qvel, zero, 0.0, ground)[2]


def _reachable(g: Geometry3D, lateral, out, stance_y):
  """A lateral end position (outward from the hip centre) within LATERAL_RANGE that keeps the feet
  MIN_FOOT_GAP apart (they do not collide in the model); `stance_y`: stance ankle − hip centre
  along y, `out` the swing side's sign."""
  closest = out * stance_y + 2 * g.half_width + MIN_FOOT_GAP
  return jnp.maximum(jnp.clip(lateral, *LATERAL_RANGE), closest)


def lateral_ankle_torque(g: Geometry3D, gains: Gains3D, lateral_speed, dcm_offset, single):
  """The stance ankle roll's local lateral control, bounded so the foot does not roll over its
  side edges (eq. 5–6 with the half width for both lever arms): −B ẏ; under the capture plan, in
  single support, the centre of pressure moved toward the DCM by k_dcm of its offset from the
  ankle (`dcm_offset`, m), which slows the sideways fall over a long single support."""
  bound = gains.k_side * g.total_mass * kin.G * g.half_width
  tau = -gains.b_ankle_roll * lateral_speed
  tau = jnp.where((gains.capture_plan > 0) & single, tau - gains.k_dcm * g.total_mass * kin.G * dcm_offset, tau)
  return jnp.clip(tau, -bound, bound)


def _foot_angles(foot, foot_d):
  """((roll, pitch, yaw), their rates as world angular velocity) of a foot."""
  return k3.rpy(foot), k3.vee(foot_d @ foot.T)


def _foot_flat(gains, leg, leg_d):
  """The ankle (pitch, roll) torques of the foot-level PD on the foot's absolute pitch and roll."""
  (f_roll, f_pitch, _), f_rate = _foot_angles(leg.foot, leg_d.foot)
  return jnp.stack([-gains.k_foot * f_pitch - gains.b_foot * f_rate[1],
                    -gains.k_foot_roll * f_roll - gains.b_foot_roll * f_rate[0]])


def _torques(g, gains, task, gs, qpos, qvel, legs, legs_d, hip_rel):
  r_body, (roll, pitch, yaw), omega = body_state(qpos, qvel)
  hip, vel = qpos[:3], qvel[:3]
  q_legs = (qpos[7:13], qpos[13:19])
  leg_mass = g.masses[1] + g.masses[2] + g.masses[3]

  # The virtual components on the body, per plane. Sagittal: hip height and pitch (the planar
  # ones); frontal: body roll, plus the swing leg's weight hanging at its hip point off the
  # centre line; transverse: body yaw.
  f_z = gains.k_z * (g.hip_height - hip[2]) - gains.b_z * vel[2] + (g.total_mass - leg_mass) * kin.G
  m_pitch = -gains.k_pitch * pitch - gains.b_pitch * omega[1]
  m_roll = -gains.k_roll * roll - gains.b_roll * omega[0]
  m_yaw = -gains.k_yaw * yaw - gains.b_yaw * omega[2]
  tau_pitch = ctl.ankle_torque(g, gains, task, vel[0])
  omega_lip = kin.lip_omega(g.hip_height)

  def stance(i):
    leg, leg_d, ql = legs[i], legs_d[i], q_legs[i]
    j = k3.stance_jacobian(g, _side(i), leg.foot, ql)  # rows hip centre xyz, body ω xyz; cols the joints
    rest = jnp.stack([0.0, 0.0, f_z, m_roll, m_pitch, m_yaw])
    # f_x, f_y such that the ankle pitch (col 4) and roll (col 5) torques are the local controls.
    a = j[:2, 4:].T
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    a = jnp.where(jnp.abs(det) < 1e-6, jnp.eye(2) * 1e-3 + a, a)
    tau_roll = lateral_ankle_torque(g, gains, vel[1], hip[1] - leg.ankle[1] + vel[1] / omega_lip, ~gs.handover)
    fxy = jnp.linalg.solve(a, jnp.stack([tau_pitch, tau_roll]) - j[:, 4:].T @ rest)
    tau = j.T @ (rest + jnp.concatenate([fxy, jnp.zeros(4)])) + k3.stance_gravity(g, _side(i), leg.foot, ql)
    return tau, jnp.zeros(6).at[4:].set(_foot_flat(gains, leg, leg_d))

  # Swing: the planar trajectory along x and z; along y a cubic from the foot's actual lateral
  # position and rate to the lateral end position, both relative to the hip centre (under the
  # capture plan the capture point ẏ/ω outward from the hip centre plus the stride's margin).
  def swing(i):
    leg, leg_d, ql = legs[i], legs_d[i], q_legs[i]
    out = _side(i)
    ref_x, ref_v = (hip[0], vel[0]) if hip_rel else (0.0, 0.0)
    x_des, vx_des = ctl._cubic(gs.swing_x0, gs.swing_v0, gs.x_end, gs.swing_time, gs.t)
    capture = _reachable(g, gains.k_capture * out * vel[1] / omega_lip + gs.y_end, out, legs[1 - i].ankle[1] - hip[1])
    y_end = jnp.where(gains.capture_plan > 0, capture, gs.y_end)
    y_des, vy_des = ctl._cubic(gs.swing_y0, gs.swing_vy0, y_end, gs.swing_time, gs.t)
    z_des, vz_des = ctl.swing_height(g, gains, gs, gains.descent_ramp)
    err = jnp.stack([ref_x + x_des, hip[1] + out * y_des, z_des]) - leg.ankle
    err_d = jnp.stack([ref_v + vx_des, vel[1] + out * vy_des, vz_des]) - leg_d.ankle
    force = gains.k_swing * err + gains.b_swing * err_d
    grav = k3.swing_gravity(g, out, r_body, ql)
    jac = k3.swing_jacobian(g, out, r_body, ql)
    (_, _, f_yaw), f_rate = _foot_angles(leg.foot, leg_d.foot)
    yaw = -gains.k_foot_yaw * f_yaw - gains.b_foot_yaw * f_rate[2]
    return grav + jnp.concatenate([yaw[None], jac[:, 1:].T @ force, _foot_flat(gains, leg, leg_d)])

  sw_tau = [swing(i) for i in (0, 1)]
  st_tau = [stance(i) for i in (0, 1)]

  def carried(i):
    """Single support: the stance hip also carries the swing hip's reaction on the body (as the
    planar stance hip does) and the swing leg's weight hanging at its hip point off the centre
    line (a roll moment about the hip centre); both as the moment M its three joints exert."""
    lever = legs[1 - i].hip - hip
    moment = gains.cancel_swing_hip * k3.hip_axes(r_body, q_legs[1 - i]) @ sw_tau[1 - i][:3]
    moment = moment + jnp.stack([lever[1], -lever[0], 0.0]) * leg_mass * kin.G
    # A hip torque τ turns the body by −axes τ.
    return jnp.concatenate([-jnp.linalg.solve(k3.hip_axes(r_body, q_legs[i]), moment), jnp.zeros(3)])

  st = gs.stance
  w = jnp.clip(gs.t / gains.handover, 0.0, 1.0)  # share of the load on the new stance leg

  def leg_torque(i):
    vmc, flat = st_tau[i]
    share = jnp.where(i == st, 1.0 - w, w)
    return jnp.where(gs.handover, share * vmc + flat, jnp.where(i == st, vmc + flat + carried(i), sw_tau[i]))

  return jnp.concatenate([leg_torque(0), leg_torque(1)])
