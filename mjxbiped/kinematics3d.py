"""Forward kinematics of the 3D biped and the Jacobians its Virtual Model Control needs.

Generalised coordinates follow the compiled model (`robots3d.JOINTS`): qpos = (hip centre x,
y, z, body quaternion w, x, y, z, then per leg, right first, hip yaw, roll, pitch, knee, ankle
pitch, roll); qvel = (hip centre velocity in world axes, body angular velocity in body axes,
joint rates), as MuJoCo's free joint has them. A leg hangs from its hip point at ±hip_half
along the body's y axis; rotations compose from the body down (yaw about z, roll about x,
pitch about y, the knee and ankle pitch about y, the ankle roll about x), and the pitch signs
are the planar model's (`kinematics`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxbiped.kinematics import G
from mjxbiped.robots import CONTACT_RADIUS
from mjxbiped.robots3d import Geometry3D


def rot_x(a):
  c, s = jnp.cos(a), jnp.sin(a)
  o, z = jnp.ones_like(a), jnp.zeros_like(a)
  return jnp.stack([jnp.stack([o, z, z]), jnp.stack([z, c, -s]), jnp.stack([z, s, c])])


def rot_y(a):
  c, s = jnp.cos(a), jnp.sin(a)
  o, z = jnp.ones_like(a), jnp.zeros_like(a)
  return jnp.stack([jnp.stack([c, z, s]), jnp.stack([z, o, z]), jnp.stack([-s, z, c])])


def rot_z(a):
  c, s = jnp.cos(a), jnp.sin(a)
  o, z = jnp.ones_like(a), jnp.zeros_like(a)
  return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def quat_mat(q):
  """Rotation matrix of the quaternion (w, x, y, z), normalised first."""
  w, x, y, z = q / jnp.linalg.norm(q)
  return jnp.stack([
      jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
      jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
      jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])])


def rpy(r):
  """(roll, pitch, yaw) of a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll)."""
  return jnp.stack([jnp.arctan2(r[2, 1], r[2, 2]), jnp.arcsin(jnp.clip(-r[2, 0], -1.0, 1.0)),
                    jnp.arctan2(r[1, 0], r[0, 0])])


def vee(s):
  """The vector of a skew-symmetric matrix."""
  return jnp.stack([s[2, 1], s[0, 2], s[1, 0]])


class Leg(NamedTuple):
  """Points of one leg (3-vectors) and its links' orientations, in the frame it is given in."""

  hip: jax.Array
  knee: jax.Array
  ankle: jax.Array
  corners: jax.Array  # (4, 3): sphere centres, in robots3d.CORNERS order (heel in/out, toe in/out)
  thigh_com: jax.Array
  shin_com: jax.Array
  foot_com: jax.Array
  foot: jax.Array  # (3, 3) foot orientation


def _down(r, length):
  return -length * r[:, 2]


def leg_in_body(g: Geometry3D, side, q):
  """One leg (`side` −1 right, +1 left) in the body frame at the hip centre, joints q (6,)."""
  hip = jnp.stack([0.0, side * g.hip_half, 0.0])
  r_thigh = rot_z(q[0]) @ rot_x(q[1]) @ rot_y(q[2])
  r_shin = r_thigh @ rot_y(q[3])
  r_foot = r_shin @ rot_y(q[4]) @ rot_x(q[5])
  knee = hip + _down(r_thigh, g.thigh)
  ankle = knee + _down(r_shin, g.shin)
  sole = -g.ankle_height + CONTACT_RADIUS
  ys = side * g.half_width
  local = jnp.stack([jnp.stack([-g.heel, -ys, sole]), jnp.stack([-g.heel, ys, sole]),
                     jnp.stack([g.toe, -ys, sole]), jnp.stack([g.toe, ys, sole])])
  return Leg(hip=hip, knee=knee, ankle=ankle, corners=ankle + local @ r_foot.T,
             thigh_com=hip + _down(r_thigh, g.thigh_com), shin_com=knee + _down(r_shin, g.shin_com),
             foot_com=ankle + r_foot @ jnp.stack([g.foot_com[0], 0.0, g.foot_com[1]]), foot=r_foot)


def to_world(leg: Leg, origin, r_body) -> Leg:
  pts = lambda p: origin + p @ r_body.T
  return Leg(*(pts(getattr(leg, f)) for f in Leg._fields[:-1]), foot=r_body @ leg.foot)


SIDES = (-1.0, 1.0)  # right, left: robots3d.SIDE in the model's leg order


def legs(g: Geometry3D, qpos):
  """(right, left) `Leg`s of configuration `qpos`, in world coordinates."""
  r_body = quat_mat(qpos[3:7])
  return tuple(to_world(leg_in_body(g, s, qpos[7 + 6 * i:13 + 6 * i]), qpos[:3], r_body)
               for i, s in enumerate(SIDES))


def qpos_rate(qpos, qvel):
  """d qpos / dt from qvel (the quaternion's rate from the body-axis angular velocity)."""
  w, x, y, z = qpos[3:7]
  ox, oy, oz = qvel[3:6]
  dq = 0.5 * jnp.stack([-x * ox - y * oy - z * oz, w * ox + y * oz - z * oy,
                        w * oy - x * oz + z * ox, w * oz + x * oy - y * ox])
  return jnp.concatenate([qvel[:3], dq, qvel[6:]])


def com(g: Geometry3D, qpos):
  """Whole-body centre of mass (x, y, z)."""
  r_body = quat_mat(qpos[3:7])
  total = g.masses[0] * (qpos[:3] + r_body[:, 2] * g.body_com)
  for leg in legs(g, qpos):
    total = total + g.masses[1] * leg.thigh_com + g.masses[2] * leg.shin_com + g.masses[3] * leg.foot_com
  return total / g.total_mass


def _body_from_foot(g: Geometry3D, side, r_foot, q):
  """(hip centre relative to the ankle, body orientation) of a stance leg whose foot is held
  at orientation `r_foot`, from its joints q."""
  leg = leg_in_body(g, side, q)
  r_body = r_foot @ leg.foot.T
  return -r_body @ leg.ankle, r_body


def stance_jacobian(g: Geometry3D, side, r_foot, q):
  """(6, 6): the body's twist (hip-centre velocity, angular velocity, world axes) per joint rate
  of a stance leg with its foot fixed, so that τ = Jᵀ (f, m) is eq. 1 for a wrench on the body."""
  p, r = _body_from_foot(g, side, r_foot, q)
  dp, dr = jax.jacfwd(lambda qq: _body_from_foot(g, side, r_foot, qq))(q)
  omega = jax.vmap(lambda d: vee(d @ r.T), in_axes=2, out_axes=1)(dr)
  return jnp.concatenate([dp, omega])


def stance_gravity(g: Geometry3D, side, r_foot, q):
  """Joint torques (6,) that hold a stance leg's thigh and shin against gravity (foot fixed)."""
  def potential(qq):
    p, r = _body_from_foot(g, side, r_foot, qq)
    leg = to_world(leg_in_body(g, side, qq), p, r)  # the ankle at the origin
    return G * (g.masses[1] * leg.thigh_com[2] + g.masses[2] * leg.shin_com[2])
  return jax.grad(potential)(q)


def swing_jacobian(g: Geometry3D, side, r_body, q):
  """(3, 4): ∂(ankle − hip centre)/∂(hip yaw, roll, pitch, knee) in world axes, body held."""
  return jax.jacfwd(lambda q4: r_body @ leg_in_body(g, side, jnp.concatenate([q4, q[4:]])).ankle)(q[:4])


def swing_gravity(g: Geometry3D, side, r_body, q):
  """Joint torques (6,) that hold a swing leg hanging from the body against gravity."""
  def potential(qq):
    leg = to_world(leg_in_body(g, side, qq), jnp.zeros(3), r_body)
    return G * (g.masses[1] * leg.thigh_com[2] + g.masses[2] * leg.shin_com[2] + g.masses[3] * leg.foot_com[2])
  return jax.grad(potential)(q)


def hip_axes(r_body, q):
  """(3, 3): the world axes of a hip's yaw, roll and pitch joints (columns), from its joints q."""
  r_yaw = r_body @ rot_z(q[0])
  return jnp.stack([r_body[:, 2], r_yaw[:, 0], (r_yaw @ rot_x(q[1]))[:, 1]], axis=1)


def sagittal(qpos, qvel):
  """The sagittal projection of a 3D state in the planar layout (`kinematics`): (hip x, hip
  height, body pitch, per leg hip pitch, knee, ankle pitch), positions and rates; the frontal
  and transverse coordinates dropped (the paper's projection onto the sagittal plane, §III)."""
  r = quat_mat(qpos[3:7])
  rates = r @ qvel[3:6]
  pick = lambda leg: leg[jnp.asarray([2, 3, 4])]
  q = jnp.concatenate([qpos[jnp.asarray([0, 2])], rpy(r)[1:2], pick(qpos[7:13]), pick(qpos[13:19])])
  v = jnp.concatenate([qvel[jnp.asarray([0, 2])], rates[1:2], pick(qvel[6:12]), pick(qvel[12:18])])
  return q, v
