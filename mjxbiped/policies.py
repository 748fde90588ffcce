"""Hand-written swing policies: a non-learning baseline and proof that the controller walks.

A foot placement from velocity alone falls within seconds from the standing start.
This one predicts the hip speed at touch-down with a linear inverted pendulum from the
stride-start state, then places the foot by that prediction.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjxbiped import kinematics as kin
from mjxbiped.controller import Gains, StrideObs, Task
from mjxbiped.robots import Geometry

FOOT_X_RANGE = (0.0, 0.2)  # m; the S1 action range of Table II


class LipParams(NamedTuple):
  a: jax.Array
  b: jax.Array
  omega: jax.Array  # sqrt(g / desired hip height)
  horizon: jax.Array  # predicted time from stride start to touch-down (s)
  desired_speed: jax.Array


def horizon(gains: Gains, swing_time):
  """The LIP's predicted time from stride start to touch-down: the swing, the descent from the
  lift height at the descent speed, and the handover (s)."""
  return swing_time + gains.lift / gains.v_descend + gains.handover


def lip_params(g: Geometry, gains: Gains, task: Task, coeffs) -> LipParams:
  """Policy parameters for one instance; `coeffs` = (a, b), the robot's `Robot.lip`."""
  return LipParams(a=coeffs[0], b=coeffs[1], omega=kin.lip_omega(g.hip_height),
                   horizon=horizon(gains, task.swing_time), desired_speed=task.desired_speed)


def lip_foot_placement(p: LipParams, obs: StrideObs) -> jax.Array:
  """Swing-foot end x relative to the hip (S1 action) from the LIP-predicted touch-down speed."""
  x0 = -obs.x_ha  # hip relative to the stance ankle
  wt = p.omega * p.horizon
  v_hat = obs.speed * jnp.cosh(wt) + x0 * p.omega * jnp.sinh(wt)
  return jnp.clip(p.a * v_hat + p.b * (v_hat - p.desired_speed), *FOOT_X_RANGE)


class LateralParams(NamedTuple):
  omega: jax.Array  # sqrt(g / desired hip height)
  horizon: jax.Array  # predicted time from stride start to touch-down (s)
  offset: jax.Array  # b: how far outside the predicted capture point the foot lands (m)
  gain: jax.Array  # on the capture point's offset ẏ/ω (robots3d.Gains3D.k_capture)


def lateral_params(g, gains, swing_time) -> LateralParams:
  """The frontal LIP placement's parameters for a stride of `swing_time` on a 3D robot. In a
  periodic gait of stride time T the hip centre stays half a step width w/2 from each stance
  foot, and the LIP meets the next foot with ẏ/ω = (w/2) tanh(ωT/2): the foot lands
  b = (w/2)(1 − tanh(ωT/2)) outside the capture point. T is the sagittal LIP's horizon."""
  omega, t = kin.lip_omega(g.hip_height), horizon(gains, swing_time)
  return LateralParams(omega=omega, horizon=t, gain=gains.k_capture,
                       offset=g.step_width / 2 * (1 - jnp.tanh(omega * t / 2)))


def lateral_placement(p: LateralParams, obs) -> jax.Array:
  """The frontal baseline: the swing ankle's lateral end position, outward from the hip centre,
  at the LIP-predicted capture point of the touch-down state plus the offset b."""
  y0 = obs.lateral_offset  # hip centre relative to the stance ankle, toward the swing side
  wt = p.omega * p.horizon
  v_hat = obs.lateral_speed * jnp.cosh(wt) + y0 * p.omega * jnp.sinh(wt)
  return p.gain * v_hat / p.omega + p.offset
