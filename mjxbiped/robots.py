"""Robots (paper Tables V and VI) → compiled MuJoCo models → one batched mjx.Model.

A robot is one `Robot` record, everything that differs between robots: masses, inertias and
lengths (plus mass and length scale factors), its controller `Gains` and its LIP heuristic's
coefficients. `ROBOTS` holds them by name; `register` adds another. `build_model` adds its body tree to `assets/scene.xml` through MjSpec and lets the MuJoCo
compiler derive everything else, so each variant is a properly compiled model (editing
`body_mass` of a compiled model would leave `body_subtreemass`, `dof_invweight0`, ... stale).
`stack_models` turns compiled variants into one batched `mjx.Model` for `vmap`.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import pathlib
from typing import ClassVar, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjxbiped import terrain

SCENE = pathlib.Path(__file__).resolve().parent.parent / "assets" / "scene.xml"

# Choices the paper leaves open, in one place, each with its reason.
BODY_COM_ABOVE_HIP = 0.20  # m; IHMC's Spring Flamingo value; the paper gives none, used for both robots.
THIGH_COM_FRACTION = 0.5  # of thigh length below the hip: mid-length, the neutral choice.
SHIN_COM_FRACTION = 0.5  # of shin length below the knee: mid-length, the neutral choice.
ANKLE_FROM_HEEL = 0.25  # of foot length: IHMC's heel 0.25 behind / toe 0.75 ahead of the ankle.
FOOT_COM_HEIGHT = 0.5  # of ankle height below the ankle, at mid-foot: a foot is a plate below the ankle.
KNEE_RANGE = (0.0, 2.6)  # rad; knee may not hyper-extend (positive = flexed, knee ahead of the leg).
CONTACT_RADIUS = 0.01  # m; heel and toe spheres, the robots' heel/toe contact sensors.
FRICTION = 1.0  # sliding friction of foot spheres on the floor; a dry floor.
SOLREF = (0.02, 1.0)  # MuJoCo's default soft contact: 20 ms time constant, critically damped.
# Only the pitch inertia matters in the plane; the other two axes copy it so the compiler's
# triangle inequality holds for any scaling.
# Mass scale multiplies every link's mass and inertia; length scale multiplies every length
# (links, foot, ankle height, COM offsets, desired hip height) and inertias by its square.

JOINTS = ("root_x", "root_z", "root_pitch", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle")
LEGS = ("r", "l")
ACTUATORS = tuple(f"{leg}_{j}" for leg in LEGS for j in ("hip", "knee", "ankle"))
CONTACT_GEOMS = tuple(f"{leg}_{end}" for leg in LEGS for end in ("heel", "toe"))


class Gains(NamedTuple):
  """Controller constants of one robot (tuned once per robot; the paper gives none)."""

  k_z: float  # stance: vertical virtual spring (N/m) ...
  b_z: float  # ... and damper (N s/m)
  k_pitch: float  # stance: rotational spring on body pitch (N m/rad) ...
  b_pitch: float  # ... and damper (N m s/rad)
  k_swing: float  # swing: world-axis springs ankle ↔ trajectory point (N/m) ...
  b_swing: float  # ... and dampers (N s/m)
  lift: float  # l_lh: swing-foot lift height (m)
  t_lift: float  # t1: time to reach the lift height (s)
  v_descend: float  # swing-foot descent speed after T_swing (m/s)
  handover: float  # double-support load hand-over after touch-down (s)
  b_ankle: float  # B_a of eq. 4 (N s); walk.Instance.ankle_gain sets it per instance
  k_toe: float  # K_au of eq. 5
  k_heel: float  # K_al of eq. 6
  k_foot: float  # foot-flat PD on the absolute foot angle (N m/rad) ...
  b_foot: float  # ... (N m s/rad); keeps light feet from tipping
  cancel_swing_hip: float  # 1: stance hip cancels the swing hip's reaction on the body


NOT_PHYSICAL = ("name", "gains", "lip")  # the fields of a Robot that are not positive numbers


@dataclasses.dataclass(frozen=True)
class Robot:
  """One planar biped: its physical description (units: kg, m, kg m²), its controller gains and
  its LIP heuristic's (a, b) of `policies.lip_foot_placement`."""

  name: str
  gains: Gains
  lip: tuple[float, float]
  body_mass: float
  thigh_mass: float
  shin_mass: float
  foot_mass: float
  body_inertia: float
  thigh_inertia: float
  shin_inertia: float
  foot_inertia: float
  thigh_length: float
  shin_length: float
  ankle_height: float
  foot_length: float
  desired_hip_height: float
  mass_scale: float = 1.0
  length_scale: float = 1.0

  dims: ClassVar[int] = 2  # the planar robots; robots3d.Robot3D is 3
  not_physical: ClassVar[tuple[str, ...]] = NOT_PHYSICAL

  def __post_init__(self):
    for f in dataclasses.fields(self):
      if f.name in self.not_physical:
        continue
      v = getattr(self, f.name)
      if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
        raise ValueError(f"robot {self.name!r}: {f.name} must be a positive finite number, got {v!r}")
      object.__setattr__(self, f.name, float(v))
    if self.desired_hip_height * 1.0 >= self.ankle_height + self.thigh_length + self.shin_length:
      raise ValueError(
          f"robot {self.name!r}: desired_hip_height {self.desired_hip_height} is out of the leg's reach "
          f"(ankle_height + thigh_length + shin_length = "
          f"{self.ankle_height + self.thigh_length + self.shin_length:.3f})")

  def scaled(self, mass_scale: float = 1.0, length_scale: float = 1.0) -> "Robot":
    return dataclasses.replace(self, mass_scale=mass_scale, length_scale=length_scale)


# B_a (the paper gives none): 640 N s for both robots, where the clip of eq. 5–6 takes over at
# a speed error of 0.01 m/s (SF) / 0.03 m/s (M2). A first probe's value, 20, clips only at
# 0.33 / 0.92 m/s; raising it made every learning row faster and let S1 learn T_s 0.5 at all
# (results/explorations/ankle_gain_exploration.json). The walking core was tuned under 20.
#
# LIP (a, b) of x_f = a v̂ + b (v̂ − ẋ_d). A first probe used (0.28, 0.10) for SF; with this
# controller that walked at 0.60 m/s, and a = 0.20 brings SF to 0.67 m/s (a 15-point batch
# sweep of a ∈ 0.20–0.28, b ∈ 0.05–0.15, all of which walked). M2 as in the probe.
SPRING_FLAMINGO = Robot(
    # Table V. Total mass 12.04 kg = body + 2 × (thigh + shin + foot).
    name="spring_flamingo", body_mass=10.00, thigh_mass=0.46, shin_mass=0.31, foot_mass=0.25,
    body_inertia=0.100, thigh_inertia=0.0125, shin_inertia=0.00949, foot_inertia=0.00134,
    thigh_length=0.42, shin_length=0.42, ankle_height=0.04, foot_length=0.15,
    desired_hip_height=0.74,
    gains=Gains(k_z=2000.0, b_z=200.0, k_pitch=300.0, b_pitch=30.0, k_swing=600.0, b_swing=20.0,
                lift=0.04, t_lift=0.1, v_descend=1.0, handover=0.03, b_ankle=640.0, k_toe=0.5, k_heel=0.5,
                k_foot=50.0, b_foot=1.0, cancel_swing_hip=1.0),
    lip=(0.20, 0.10))

M2 = Robot(
    # Table VI, pitch (y) axis. Total mass 25.00 kg.
    name="m2", body_mass=12.82, thigh_mass=2.74, shin_mass=2.69, foot_mass=0.66,
    body_inertia=0.230, thigh_inertia=0.0443, shin_inertia=0.0542, foot_inertia=0.00152,
    thigh_length=0.432, shin_length=0.432, ankle_height=0.0764, foot_length=0.20,
    desired_hip_height=0.84,
    gains=Gains(k_z=2655.0, b_z=476.0, k_pitch=1019.0, b_pitch=56.0, k_swing=2302.0, b_swing=154.0,
                lift=0.043, t_lift=0.1, v_descend=1.15, handover=0.023, b_ankle=640.0, k_toe=0.5, k_heel=0.5,
                k_foot=50.0, b_foot=1.0, cancel_swing_hip=1.0),
    lip=(0.186, 0.084))

ROBOTS = {r.name: r for r in (SPRING_FLAMINGO, M2)}


# How each controller constant follows a variant of mass scale μ and length scale λ under the
# "scaled" gain law (`walk.Instance.gain_law`): exponents (of μ, of λ), from Froude similarity at
# the same gravity: forces go with M g, torques with M g l, time with √(l / g), so a linear
# spring (N/m) goes with μ/λ, a linear damper with μ/√λ, a rotational spring (N m/rad) with μλ,
# a rotational damper with μλ^1.5, B_a (N s, torque per speed) with μ√λ, heights with λ, times
# and the descent speed with √λ; the fractions of M g (K_au, K_al, eq. 5-6; the lateral K) and
# the LIP's capture gain are dimensionless. The step width follows the hip spacing elsewhere.
GAIN_LAWS = dict(
    k_z=(1, -1), b_z=(1, -0.5), k_pitch=(1, 1), b_pitch=(1, 1.5), k_swing=(1, -1), b_swing=(1, -0.5),
    lift=(0, 1), t_lift=(0, 0.5), v_descend=(0, 0.5), handover=(0, 0.5), b_ankle=(1, 0.5), k_toe=(0, 0),
    k_heel=(0, 0), k_foot=(1, 1), b_foot=(1, 1.5), cancel_swing_hip=(0, 0),
    k_roll=(1, 1), b_roll=(1, 1.5), b_ankle_roll=(1, 0.5), k_side=(0, 0), k_foot_roll=(1, 1), b_foot_roll=(1, 1.5),
    step_width=(0, 0), k_capture=(0, 0), descent_ramp=(0, 0.5), capture_plan=(0, 0), k_dcm=(0, 0),
    k_yaw=(1, 1), b_yaw=(1, 1.5), k_foot_yaw=(1, 1), b_foot_yaw=(1, 1.5))
GAIN_LAW_NAMES = ("nominal", "scaled")


def scaled_gains(gains, mass_scale: float, length_scale: float):
  """A robot's gains (`Gains`, or a 3D robot's) carried to a variant by `GAIN_LAWS`."""
  return gains._replace(**{f: getattr(gains, f) * mass_scale ** GAIN_LAWS[f][0] * length_scale ** GAIN_LAWS[f][1]
                           for f in gains._fields})


def scaled_lip(lip, length_scale: float):
  """The LIP heuristic's (a, b) of `policies.lip_foot_placement` (seconds: x_f per m/s) carried
  to a variant of length scale λ: × √λ."""
  return tuple(c * length_scale ** 0.5 for c in lip)


def register(robot: Robot) -> Robot:
  """Adds `robot` to ROBOTS under its name (then `--robot NAME` and `walk.Instance(robot=NAME)`
  run it); refuses a name already taken."""
  if robot.name in ROBOTS:
    raise ValueError(f"robot: {robot.name!r} is already registered")
  ROBOTS[robot.name] = robot
  return robot


def get_robot(name: str, mass_scale: float = 1.0, length_scale: float = 1.0, hip_spacing_scale: float = 1.0) -> Robot:
  """The named robot at the given scales; refuses unknown names, non-positive scales and a hip
  spacing scale other than 1 on a planar robot (where the legs have no spacing)."""
  if name not in ROBOTS:
    raise ValueError(f"robot: unknown robot {name!r}; known: {', '.join(ROBOTS)}")
  for field, v in (("mass_scale", mass_scale), ("length_scale", length_scale), ("hip_spacing_scale", hip_spacing_scale)):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
      raise ValueError(f"{field} must be a positive number, got {v!r}")
  if ROBOTS[name].dims == 2:
    if hip_spacing_scale != 1.0:
      raise ValueError(f"hip_spacing_scale applies to a 3D robot only; {name!r} is planar (got {hip_spacing_scale})")
    return ROBOTS[name].scaled(mass_scale, length_scale)
  return ROBOTS[name].scaled(mass_scale, length_scale, hip_spacing_scale)


class Geometry(NamedTuple):
  """What the controller knows of one (scaled) robot, as array leaves so variants vmap.

  Lengths in m, masses in kg. x is forward, z up; offsets are from each link's proximal joint.
  """

  thigh: jax.Array  # hip → knee
  shin: jax.Array  # knee → ankle
  ankle_height: jax.Array  # ankle axis → sole
  heel: jax.Array  # ankle → heel, horizontal (l_ah-x of eq. 6)
  toe: jax.Array  # ankle → toe, horizontal (l_at-x of eq. 5)
  body_com: jax.Array  # hip → body COM, along the body's up axis
  thigh_com: jax.Array  # hip → thigh COM, along the thigh
  shin_com: jax.Array  # knee → shin COM, along the shin
  foot_com: jax.Array  # (x, z) of the foot COM in the foot frame
  masses: jax.Array  # body, thigh, shin, foot
  total_mass: jax.Array
  hip_height: jax.Array  # desired hip height


def geometry(p: Robot, xp=jnp):
  """The scaled geometry of `p` (float32 for the controller; `xp=np` gives float64): a
  `Geometry`, or for a 3D robot a `robots3d.Geometry3D`."""
  if p.dims == 3:
    return robots3d.geometry(p, xp)
  return planar_geometry(p, xp)


def planar_geometry(p: Robot, xp=jnp) -> Geometry:
  """The sagittal geometry of `p`: the planar robot's, and the sagittal plane of a 3D one."""
  s, m = p.length_scale, p.mass_scale
  foot = p.foot_length * s
  heel = ANKLE_FROM_HEEL * foot
  f32 = lambda v: xp.asarray(v, xp.float32 if xp is jnp else xp.float64)
  masses = np.array([p.body_mass, p.thigh_mass, p.shin_mass, p.foot_mass]) * m
  return Geometry(
      thigh=f32(p.thigh_length * s), shin=f32(p.shin_length * s), ankle_height=f32(p.ankle_height * s),
      heel=f32(heel), toe=f32(foot - heel), body_com=f32(BODY_COM_ABOVE_HIP * s),
      thigh_com=f32(THIGH_COM_FRACTION * p.thigh_length * s),
      shin_com=f32(SHIN_COM_FRACTION * p.shin_length * s),
      foot_com=f32([foot / 2 - heel, -FOOT_COM_HEIGHT * p.ankle_height * s]),
      masses=f32(masses), total_mass=f32(masses[0] + 2 * masses[1:].sum()),
      hip_height=f32(p.desired_hip_height * s))


MAX_TIMESTEP = 0.01  # s; the largest physics time step `build_model` accepts.


def check_timestep(timestep: float | None) -> float | None:
  """`timestep` as a float (None stays None: the scene's); refuses anything but a finite
  number in (0, MAX_TIMESTEP] s."""
  if timestep is None:
    return None
  if (isinstance(timestep, bool) or not isinstance(timestep, numbers.Real) or not math.isfinite(timestep)
      or not 0 < timestep <= MAX_TIMESTEP):
    raise ValueError(f"timestep must be a finite number in (0, {MAX_TIMESTEP}] s, got {timestep!r}")
  return float(timestep)


def scene_spec(name: str, timestep: float | None, ground: bool) -> mujoco.MjSpec:
  """The scene (assets/scene.xml) as a spec named `name`, its time step `timestep` (None: the
  scene's), with the uneven ground's planks where `ground` (`terrain.add_to`)."""
  timestep = check_timestep(timestep)
  spec = mujoco.MjSpec.from_file(str(SCENE))
  spec.modelname = name
  spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
  if timestep is not None:
    spec.option.timestep = timestep
  if ground:
    terrain.add_to(spec)
  return spec


def build_model(p: Robot, timestep: float | None = None, ground: bool = False) -> mujoco.MjModel:
  """Compiles robot `p` into the scene: planar base (slide x, slide z, hinge pitch), two legs.

  `timestep`: the physics time step (s); None keeps the scene's (assets/scene.xml). `ground`:
  the scene has the uneven ground's planks (flat until their heights are set) for a floor.
  """
  if p.dims == 3:
    return robots3d.build_model(p, timestep, ground)
  g = geometry(p, xp=np)
  inertia_scale = p.mass_scale * p.length_scale**2
  spec = scene_spec(f"{p.name}_m{p.mass_scale:g}_l{p.length_scale:g}", timestep, ground)

  def set_inertial(body, mass, inertia, ipos):
    body.mass = float(mass)
    body.inertia = [inertia * inertia_scale] * 3
    body.ipos = [float(ipos[0]), 0.0, float(ipos[1])]
    body.explicitinertial = True

  def visual(body, fromto, size, rgba):
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=fromto, size=[size, 0, 0],
                  contype=0, conaffinity=0, rgba=rgba, mass=0)

  torso = spec.worldbody.add_body(name="torso")
  set_inertial(torso, g.masses[0], p.body_inertia, (0.0, g.body_com))
  torso.add_joint(name="root_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
  torso.add_joint(name="root_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
  torso.add_joint(name="root_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
  visual(torso, [0, 0, 0, 0, 0, 2 * g.body_com], 0.04 * p.length_scale, [0.7, 0.7, 0.7, 1])
  torso.add_site(name="hip", pos=[0, 0, 0])
  for leg, y, rgba in (("r", -0.05, [0.8, 0.3, 0.3, 1]), ("l", 0.05, [0.3, 0.5, 0.8, 1])):
    thigh = torso.add_body(name=f"{leg}_thigh", pos=[0, y, 0])
    set_inertial(thigh, g.masses[1], p.thigh_inertia, (0.0, -g.thigh_com))
    thigh.add_joint(name=f"{leg}_hip", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    visual(thigh, [0, 0, 0, 0, 0, -g.thigh], 0.02, rgba)
    shin = thigh.add_body(name=f"{leg}_shin", pos=[0, 0, -g.thigh])
    set_inertial(shin, g.masses[2], p.shin_inertia, (0.0, -g.shin_com))
    shin.add_joint(name=f"{leg}_knee", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE, range=list(KNEE_RANGE))
    visual(shin, [0, 0, 0, 0, 0, -g.shin], 0.018, rgba)
    foot = shin.add_body(name=f"{leg}_foot", pos=[0, 0, -g.shin])
    set_inertial(foot, g.masses[3], p.foot_inertia, g.foot_com)
    foot.add_joint(name=f"{leg}_ankle", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    z = -g.ankle_height + CONTACT_RADIUS
    visual(foot, [0, 0, 0, -g.heel, 0, z], 0.01, rgba)
    visual(foot, [0, 0, 0, g.toe, 0, z], 0.01, rgba)
    for end, x in (("heel", -g.heel), ("toe", g.toe)):
      foot.add_geom(name=f"{leg}_{end}", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[x, 0, z],
                    size=[CONTACT_RADIUS, 0, 0], contype=1, conaffinity=0, condim=3,
                    friction=[FRICTION, 0.005, 0.0001], solref=list(SOLREF), rgba=rgba, mass=0)
  for name in ACTUATORS:
    spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0])
  return spec.compile()


def stack_models(models: Sequence[mujoco.MjModel]) -> mjx.Model:
  """One batched mjx.Model (leading axis = instance) from compiled variants of one layout.

  Each distinct model (by identity) is put once and the batch gathers from those, so a batch
  of many instances over few variants costs little. Only `jax.Array` leaves are stacked;
  numpy (static) fields come from the first model, since some (e.g. `geom_rbound_hfield`)
  may differ between variants but are unused here.
  """
  if not models:
    raise ValueError("stack_models: no models given")
  unique, index = {}, []
  for m in models:
    index.append(unique.setdefault(id(m), (len(unique), m))[0])
  # On this process's device: with several processes jax.devices()[0] may be another's.
  puts = [jax.tree.flatten(mjx.put_model(m, device=jax.local_devices()[0])) for _, m in unique.values()]
  (leaves0, treedef), index = puts[0], np.asarray(index)
  stacked = [jnp.asarray(np.stack([np.asarray(p[0][i]) for p in puts])[index]) if isinstance(x, jax.Array) else x
             for i, x in enumerate(leaves0)]
  return jax.tree.unflatten(treedef, stacked)


def model_axes(batched: mjx.Model):
  """`in_axes` for a model built by `stack_models`: 0 on array leaves, None on static ones."""
  return jax.tree.map(lambda x: 0 if isinstance(x, jax.Array) else None, batched)


from mjxbiped import robots3d  # noqa: E402  (M2 in 3D builds on the records above; geometry and build_model use it)

ROBOTS[robots3d.M2_3D.name] = robots3d.M2_3D
