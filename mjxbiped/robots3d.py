"""M2 in 3D (paper §II, Table VI): a free-floating body and six actuated joints per leg.

The sagittal description (masses, pitch inertias, lengths, the open choices of `robots`) is the
planar M2's, so the sagittal plane of `m2_3d` is the planar robot's and its gains carry over;
Table VI adds the principal inertias about x and z, the hip spacing and the foot width. The
frontal and transverse planes' gains and the frontal LIP placement are ours (the paper leaves
both planes to later work, §VII). `build_model` compiles one variant through MjSpec as the
planar robots are compiled, so mass, length and hip-spacing variants stack into one `mjx.Model`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxbiped import robots
from mjxbiped.robots import (ANKLE_FROM_HEEL, BODY_COM_ABOVE_HIP, CONTACT_RADIUS, FOOT_COM_HEIGHT, FRICTION,
                             KNEE_RANGE, SHIN_COM_FRACTION, SOLREF, THIGH_COM_FRACTION)

# Per leg, from the body down (paper §II): the hip's three axes meet at the hip point, the
# ankle's two at the ankle point; yaw about z, roll about x, pitch about y (the planar signs).
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
JOINTS = tuple(f"{leg}_{j}" for leg in robots.LEGS for j in LEG_JOINTS)
ACTUATORS = JOINTS
CORNERS = ("heel_in", "heel_out", "toe_in", "toe_out")
CONTACT_GEOMS = tuple(f"{leg}_{c}" for leg in robots.LEGS for c in CORNERS)
SIDE = {"r": -1.0, "l": 1.0}  # the leg's side along y (x forward, z up: the left leg is at +y)
# The narrowest hip spacing accepted: the feet under their hips must stay a foot width plus
# 2 cm apart, or they would overlap (the feet do not collide with each other in the model).
FOOT_CLEARANCE = 0.02  # m
# No limits on hip yaw and roll or the ankle roll: the controller keeps them small, and every
# limited joint adds constraint rows to each physics step. The knee keeps the planar range.


class Gains3D(NamedTuple):
  """The planar `robots.Gains` (sagittal plane) and the frontal and transverse planes' constants."""

  k_z: float
  b_z: float
  k_pitch: float
  b_pitch: float
  k_swing: float
  b_swing: float
  lift: float
  t_lift: float
  v_descend: float
  handover: float
  b_ankle: float
  k_toe: float
  k_heel: float
  k_foot: float
  b_foot: float
  cancel_swing_hip: float
  # frontal plane
  k_roll: float  # stance: rotational spring on body roll (N m/rad) ...
  b_roll: float  # ... and damper (N m s/rad)
  b_ankle_roll: float  # stance ankle roll: τ = −B (ẏ − 0), the lateral analogue of eq. 4 (N s) ...
  k_side: float  # ... clipped to ±K M g (foot width / 2), eq. 5–6 across the foot
  k_foot_roll: float  # foot-level PD on the absolute foot roll, swing and stance (N m/rad) ...
  b_foot_roll: float  # ... (N m s/rad): below 2 I/dt for the foot's small roll inertia
  step_width: float  # the frontal LIP placement's desired step width, at length scale 1 (m) ...
  k_capture: float  # ... and its gain on the predicted capture point's offset ẏ/ω (1: the LIP's)
  descent_ramp: float  # s over which the swing foot's descent reaches v_descend (`controller.swing_height`)
  # The capture plan (`controller3d`; walk.Instance.frontal_plan): 1 re-aims the swing foot every
  # control step at the capture point, 0 plans it once at stride start (the stride plan) ...
  capture_plan: float
  k_dcm: float  # ... and under it the stance ankle roll moves the CoP toward the DCM by this share of its offset
  # transverse plane
  k_yaw: float  # stance: rotational spring on body yaw (N m/rad) ...
  b_yaw: float  # ... and damper (N m s/rad)
  k_foot_yaw: float  # swing hip yaw: PD keeping the swing foot pointing forward (N m/rad) ...
  b_foot_yaw: float  # ... (N m s/rad)


@dataclasses.dataclass(frozen=True)
class Robot3D(robots.Robot):
  """A 3D biped: the planar description plus Table VI's other principal inertias (x, z), the hip
  spacing and the foot width. `body_inertia` etc. stay the pitch (y) inertias."""

  body_inertia_xz: tuple[float, float] = (0.0, 0.0)
  thigh_inertia_xz: tuple[float, float] = (0.0, 0.0)
  shin_inertia_xz: tuple[float, float] = (0.0, 0.0)
  foot_inertia_xz: tuple[float, float] = (0.0, 0.0)
  hip_spacing: float = 0.0
  foot_width: float = 0.0
  hip_spacing_scale: float = 1.0

  dims = 3
  not_physical = robots.NOT_PHYSICAL + ("body_inertia_xz", "thigh_inertia_xz", "shin_inertia_xz", "foot_inertia_xz")

  def __post_init__(self):
    super().__post_init__()
    for f in ("body_inertia_xz", "thigh_inertia_xz", "shin_inertia_xz", "foot_inertia_xz"):
      v = getattr(self, f)
      if len(v) != 2 or not all(isinstance(x, numbers.Real) and math.isfinite(x) and x > 0 for x in v):
        raise ValueError(f"robot {self.name!r}: {f} must be two positive numbers (x, z), got {v!r}")
    spacing = self.hip_spacing * self.hip_spacing_scale
    if spacing < self.foot_width + FOOT_CLEARANCE:
      raise ValueError(
          f"robot {self.name!r}: hip spacing {spacing:.3f} m (hip_spacing × hip_spacing_scale) makes the feet "
          f"collide: it must be at least the foot width {self.foot_width} m + {FOOT_CLEARANCE} m")

  def scaled(self, mass_scale: float = 1.0, length_scale: float = 1.0, hip_spacing_scale: float = 1.0) -> "Robot3D":
    return dataclasses.replace(self, mass_scale=mass_scale, length_scale=length_scale,
                               hip_spacing_scale=hip_spacing_scale)


# Frontal and transverse gains (the paper gives none): chosen on the nominal robot under the
# hand-written policies, the body roll spring as stiff as the pitch spring, since Table VI's
# roll and pitch inertias are equal. The sagittal LIP placement keeps the planar M2's b but a
# smaller a (0.12 against 0.186): with the planar a the 3D walk settles at 0.65 m/s, 7 % under
# ẋ_d (a and b swept on 33 random variants off the 8 × 8 grid).
M2_3D = Robot3D(
    name="m2_3d", gains=Gains3D(*robots.M2.gains, k_roll=1019.0, b_roll=56.0, b_ankle_roll=0.0, k_side=0.5,
                                k_foot_roll=50.0, b_foot_roll=0.3,
                                step_width=0.184, k_capture=1.0, descent_ramp=0.05, capture_plan=0.0, k_dcm=0.6, k_yaw=300.0, b_yaw=30.0, k_foot_yaw=50.0, b_foot_yaw=2.0),
    lip=(0.12, robots.M2.lip[1]),
    **{f.name: getattr(robots.M2, f.name) for f in dataclasses.fields(robots.Robot)
       if f.name not in ("name", "gains", "lip")},
    body_inertia_xz=(0.230, 0.206), thigh_inertia_xz=(0.0443, 0.00356), shin_inertia_xz=(0.0542, 0.00346),
    foot_inertia_xz=(0.000363, 0.00170), hip_spacing=0.184, foot_width=0.089)


class Geometry3D(NamedTuple):
  """What the 3D controller knows of one (scaled) robot: the planar `robots.Geometry` fields
  (the sagittal plane's) and the frontal ones, as array leaves so variants vmap."""

  thigh: jax.Array
  shin: jax.Array
  ankle_height: jax.Array
  heel: jax.Array
  toe: jax.Array
  body_com: jax.Array
  thigh_com: jax.Array
  shin_com: jax.Array
  foot_com: jax.Array  # (x, z) in the foot frame
  masses: jax.Array  # body, thigh, shin, foot
  total_mass: jax.Array
  hip_height: jax.Array
  hip_half: jax.Array  # hip point → body centre line, along y (half the hip spacing)
  half_width: jax.Array  # ankle → the foot's side edge (half the foot width)
  step_width: jax.Array  # desired step width of the frontal placement


def geometry(p: Robot3D, xp=jnp) -> Geometry3D:
  """The scaled geometry of `p` (float32 for the controller; `xp=np` gives float64)."""
  planar = robots.planar_geometry(p, xp)
  f = lambda v: xp.asarray(v, xp.float32 if xp is jnp else xp.float64)
  s = p.length_scale
  spacing = p.hip_spacing * p.hip_spacing_scale * s
  return Geometry3D(*planar, hip_half=f(spacing / 2), half_width=f(p.foot_width * s / 2),
                    step_width=f(p.gains.step_width * p.hip_spacing_scale * s))


def build_model(p: Robot3D, timestep: float | None = None, ground: bool = False) -> mujoco.MjModel:
  """Compiles `p` into the scene (`robots.scene_spec`): a free joint at the body's hip centre,
  six hinges per leg, four corner spheres per foot (M2's toe and heel force sensors, two of
  each per foot)."""
  g = geometry(p, xp=np)
  inertia_scale = p.mass_scale * p.length_scale**2
  spec = robots.scene_spec(f"{p.name}_m{p.mass_scale:g}_l{p.length_scale:g}_w{p.hip_spacing_scale:g}", timestep,
                           ground)

  def set_inertial(body, mass, pitch_inertia, xz, ipos):
    body.mass = float(mass)
    body.inertia = [xz[0] * inertia_scale, pitch_inertia * inertia_scale, xz[1] * inertia_scale]
    body.ipos = [float(ipos[0]), 0.0, float(ipos[1])]
    body.explicitinertial = True

  def visual(body, fromto, size, rgba):
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=fromto, size=[size, 0, 0],
                  contype=0, conaffinity=0, rgba=rgba, mass=0)

  hinge = mujoco.mjtJoint.mjJNT_HINGE
  axes = dict(yaw=[0, 0, 1], roll=[1, 0, 0], pitch=[0, 1, 0])
  torso = spec.worldbody.add_body(name="torso")
  set_inertial(torso, g.masses[0], p.body_inertia, p.body_inertia_xz, (0.0, g.body_com))
  torso.add_freejoint(name="root")
  visual(torso, [0, 0, 0, 0, 0, 2 * g.body_com], 0.04 * p.length_scale, [0.7, 0.7, 0.7, 1])
  visual(torso, [0, -g.hip_half, 0, 0, g.hip_half, 0], 0.03 * p.length_scale, [0.7, 0.7, 0.7, 1])
  for leg, rgba in (("r", [0.8, 0.3, 0.3, 1]), ("l", [0.3, 0.5, 0.8, 1])):
    y = SIDE[leg] * g.hip_half
    thigh = torso.add_body(name=f"{leg}_thigh", pos=[0, y, 0])
    set_inertial(thigh, g.masses[1], p.thigh_inertia, p.thigh_inertia_xz, (0.0, -g.thigh_com))
    for j in ("yaw", "roll", "pitch"):  # in this order from the body: MuJoCo composes a body's joints so
      thigh.add_joint(name=f"{leg}_hip_{j}", type=hinge, axis=axes[j])
    visual(thigh, [0, 0, 0, 0, 0, -g.thigh], 0.025, rgba)
    shin = thigh.add_body(name=f"{leg}_shin", pos=[0, 0, -g.thigh])
    set_inertial(shin, g.masses[2], p.shin_inertia, p.shin_inertia_xz, (0.0, -g.shin_com))
    shin.add_joint(name=f"{leg}_knee", type=hinge, axis=axes["pitch"], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                   range=list(KNEE_RANGE))
    visual(shin, [0, 0, 0, 0, 0, -g.shin], 0.022, rgba)
    foot = shin.add_body(name=f"{leg}_foot", pos=[0, 0, -g.shin])
    set_inertial(foot, g.masses[3], p.foot_inertia, p.foot_inertia_xz, g.foot_com)
    foot.add_joint(name=f"{leg}_ankle_pitch", type=hinge, axis=axes["pitch"])
    foot.add_joint(name=f"{leg}_ankle_roll", type=hinge, axis=axes["roll"])
    z = -g.ankle_height + CONTACT_RADIUS
    foot.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[(g.toe - g.heel) / 2, 0, z],
                  size=[(g.toe + g.heel) / 2, g.half_width, CONTACT_RADIUS], contype=0, conaffinity=0,
                  rgba=rgba, mass=0)
    visual(foot, [0, 0, 0, 0, 0, z], 0.015, rgba)
    for end, x in (("heel", -g.heel), ("toe", g.toe)):
      for side, sy in (("in", -SIDE[leg]), ("out", SIDE[leg])):
        foot.add_geom(name=f"{leg}_{end}_{side}", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[x, sy * g.half_width, z],
                      size=[CONTACT_RADIUS, 0, 0], contype=1, conaffinity=0, condim=3,
                      friction=[FRICTION, 0.005, 0.0001], solref=list(SOLREF), rgba=rgba, mass=0)
  for name in ACTUATORS:
    spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0])
  return spec.compile()
