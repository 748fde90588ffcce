"""Planar forward kinematics of the biped and the Jacobians Virtual Model Control needs.

Generalised coordinates follow the compiled model (`robots.JOINTS`):
q = (x, z, pitch, r_hip, r_knee, r_ankle, l_hip, l_knee, l_ankle); x, z are the hip.
All hinges turn about +y, so a link's world angle is the sum of the angles above it, and a
point (a, c) of a link at angle φ sits at (a cos φ + c sin φ, −a sin φ + c cos φ) from its joint.
Positive pitch leans the body forward, positive hip swings the leg back, positive knee flexes,
positive ankle turns the toe down.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxbiped.robots import CONTACT_RADIUS, Geometry

G = 9.81


def lip_omega(hip_height):
  """ω = sqrt(g / z) of the linear inverted pendulum at hip height z (1/s)."""
  return jnp.sqrt(G / hip_height)


def rot(phi, a, c):
  """Point (a, c) of a link at world angle `phi`, in world axes relative to its joint."""
  return jnp.stack([a * jnp.cos(phi) + c * jnp.sin(phi), -a * jnp.sin(phi) + c * jnp.cos(phi)])


def down(phi, length):
  return rot(phi, 0.0, -length)


class Leg(NamedTuple):
  """World positions (x, z) of one leg's points and its foot's world angle."""

  knee: jax.Array
  ankle: jax.Array
  heel: jax.Array  # centre of the heel contact sphere
  toe: jax.Array
  thigh_com: jax.Array
  shin_com: jax.Array
  foot_com: jax.Array
  foot_angle: jax.Array


def leg_points(g: Geometry, hip, pitch, q_leg) -> Leg:
  """Positions of one leg hanging from `hip`, with joint angles q_leg = (hip, knee, ankle)."""
  phi_t = pitch + q_leg[0]
  phi_s = phi_t + q_leg[1]
  phi_f = phi_s + q_leg[2]
  knee = hip + down(phi_t, g.thigh)
  ankle = knee + down(phi_s, g.shin)
  sole = -g.ankle_height + CONTACT_RADIUS
  return Leg(
      knee=knee, ankle=ankle,
      heel=ankle + rot(phi_f, -g.heel, sole), toe=ankle + rot(phi_f, g.toe, sole),
      thigh_com=hip + down(phi_t, g.thigh_com), shin_com=knee + down(phi_s, g.shin_com),
      foot_com=ankle + rot(phi_f, g.foot_com[0], g.foot_com[1]), foot_angle=phi_f)


def legs(g: Geometry, q):
  """(right, left) `Leg`s of configuration q."""
  hip = q[:2]
  return leg_points(g, hip, q[2], q[3:6]), leg_points(g, hip, q[2], q[6:9])


def com(g: Geometry, q):
  """Whole-body centre of mass (x, z)."""
  body = q[:2] + rot(q[2], 0.0, g.body_com)
  total = g.masses[0] * body
  for leg in legs(g, q):
    total = total + g.masses[1] * leg.thigh_com + g.masses[2] * leg.shin_com + g.masses[3] * leg.foot_com
  return total / g.total_mass


def stance_pose(g: Geometry, foot_angle, q_leg):
  """(hip x, hip z) relative to a fixed stance ankle, and body pitch, from q_leg = (hip, knee, ankle).

  The stance leg is the chain foot → shin → thigh → body with the foot held at `foot_angle`.
  """
  phi_s = foot_angle - q_leg[2]
  phi_t = phi_s - q_leg[1]
  hip = -down(phi_s, g.shin) - down(phi_t, g.thigh)
  return jnp.concatenate([hip, (phi_t - q_leg[0])[None]])


def stance_jacobian(g: Geometry, foot_angle, q_leg):
  """∂(hip x, hip z, pitch)/∂(hip, knee, ankle): τ = Jᵀ (f_x, f_z, m_α) is eq. 1 for the stance leg."""
  return jax.jacfwd(lambda ql: stance_pose(g, foot_angle, ql))(q_leg)


def stance_gravity(g: Geometry, foot_angle, q_leg):
  """Joint torques (hip, knee, ankle) that hold the stance thigh and shin against gravity."""
  def potential(ql):
    phi_s = foot_angle - ql[2]
    knee = -down(phi_s, g.shin)
    shin_com = knee + down(phi_s, g.shin_com)
    thigh_com = knee - down(phi_s - ql[1], g.thigh - g.thigh_com)
    return G * (g.masses[2] * shin_com[1] + g.masses[1] * thigh_com[1])
  return jax.grad(potential)(q_leg)


def swing_jacobian(g: Geometry, pitch, q_leg):
  """∂(ankle − hip)(x, z)/∂(hip, knee) of a swing leg at body pitch `pitch`."""
  return jax.jacfwd(lambda qhk: leg_points(g, jnp.zeros(2), pitch, jnp.append(qhk, 0.0)).ankle)(q_leg[:2])


def swing_gravity(g: Geometry, pitch, q_leg):
  """Joint torques (hip, knee, ankle) that hold a swing leg hanging from the hip against gravity."""
  def potential(ql):
    p = leg_points(g, jnp.zeros(2), pitch, ql)
    return G * (g.masses[1] * p.thigh_com[1] + g.masses[2] * p.shin_com[1] + g.masses[3] * p.foot_com[1])
  return jax.grad(potential)(q_leg)
