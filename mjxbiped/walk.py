"""Batches of walking instances: validate on the host, compile variants, run one jitted call.

An `Instance` is one robot variant with one task. `build_batch` compiles each distinct
variant once with the MuJoCo compiler and stacks everything into one `rollout.Env` with a
leading batch axis.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import controller3d
from mjxbiped import kinematics as kin
from mjxbiped import policies, results, robots, rollout, terrain

SWING_TIME_RANGE = (0.20, 1.00)  # s; the paper's action set of Tables III–IV
MAX_SLOPE = 30.0  # degrees: steeper ground than a biped's foot holds without a grip model
# The disturbance fields of an Instance and their defaults (no disturbance); records leave them out there.
PERTURB_DEFAULTS = dict(slope=0.0, push=0.0, lateral_push=0.0, push_phase=0.5, push_stride=10, sensor_noise=0.0,
                        noise_seed=0, ground_height=0.0, ground_seed=0)


# A 3D robot's lateral foot placement (controller3d): planned once at stride start by the LIP
# prediction, or re-aimed every control step at the capture point (the stance ankle roll holding
# the DCM), which a swing time learned per stride needs.
FRONTAL_PLANS = ("stride", "capture")


@dataclasses.dataclass(frozen=True)
class Instance:
  robot: str = "spring_flamingo"
  mass_scale: float = 1.0
  length_scale: float = 1.0
  swing_time: float = 0.3
  step_length: float = 0.3
  initial_speed: float = 0.4
  desired_speed: float = 0.7
  ankle_control: bool = True
  ankle_gain: float | None = None  # B_a of eq. 4 (N s); None: the robot's (robots.Robot.gains)
  hip_spacing_scale: float = 1.0  # a 3D robot's hip spacing (and step width) × this
  frontal_plan: str = "stride"  # a 3D robot's lateral foot placement (FRONTAL_PLANS, controller3d)
  # The controller's gains and the LIP heuristic's (a, b): the robot's own ("nominal", on every
  # variant) or carried to the variant's mass and lengths ("scaled", robots.GAIN_LAWS).
  gain_law: str = "nominal"
  # Disturbances (rollout.Perturb; none by default): the ground's slope in degrees (uphill
  # positive: gravity tilted by it in the sagittal plane, so the controller reads heights and
  # angles in the slope's frame); one push on the body, an impulse in N s forward (and, on a 3D
  # robot, sideways toward +y) at `push_phase` of the swing time into the stride after
  # `push_stride` touch-downs; Gaussian noise of σ `sensor_noise` on every position the
  # controller reads (m, rad) and 10 σ on every rate (per s), its draws from `noise_seed`;
  # uneven ground (`terrain`): random steps up to `ground_height` m, their heights drawn by `ground_seed`.
  slope: float = 0.0
  push: float = 0.0
  lateral_push: float = 0.0
  push_phase: float = 0.5
  push_stride: int = 10
  sensor_noise: float = 0.0
  noise_seed: int = 0
  ground_height: float = 0.0
  ground_seed: int = 0

  def __post_init__(self):
    if self.ankle_gain is None and self.robot in robots.ROBOTS:
      object.__setattr__(self, "ankle_gain", robots.ROBOTS[self.robot].gains.b_ankle)

  @property
  def variant(self) -> tuple:
    """What the MuJoCo compiler builds: (robot, mass scale, length scale, hip spacing scale)."""
    return self.robot, self.mass_scale, self.length_scale, self.hip_spacing_scale

  @property
  def dims(self) -> int:
    return robots.ROBOTS[self.robot].dims

  def record(self) -> dict:
    """The fields as a dict, without the 3D-only hip spacing scale where it is 1 and the gain law
    where it is nominal (so records, tables and run fingerprints read as before they existed)."""
    d = dataclasses.asdict(self)
    if d["hip_spacing_scale"] == 1.0:
      del d["hip_spacing_scale"]
    if d["frontal_plan"] == "stride":
      del d["frontal_plan"]
    if d["gain_law"] == "nominal":
      del d["gain_law"]
    for name, default in PERTURB_DEFAULTS.items():
      if d[name] == default:
        del d[name]
    return d

  @property
  def perturbed(self) -> bool:
    return any(getattr(self, n) != v for n, v in PERTURB_DEFAULTS.items())

  def gains(self) -> robots.Gains:
    """The controller gains of this instance (its ankle gain, under its gain law)."""
    g = robots.ROBOTS[self.robot].gains._replace(b_ankle=float(self.ankle_gain))
    if self.dims == 3:
      g = g._replace(capture_plan=float(self.frontal_plan == "capture"))
    return robots.scaled_gains(g, self.mass_scale, self.length_scale) if self.gain_law == "scaled" else g

  def lip(self) -> tuple[float, float]:
    """The LIP heuristic's (a, b) under this instance's gain law."""
    lip = robots.ROBOTS[self.robot].lip
    return robots.scaled_lip(lip, self.length_scale) if self.gain_law == "scaled" else lip

  def validate(self):
    """Refuses bad settings with a message naming the field (before anything compiles)."""
    robots.get_robot(*self.variant)
    lo, hi = SWING_TIME_RANGE
    if not lo - 1e-9 <= self.swing_time <= hi + 1e-9:
      raise ValueError(f"swing_time must lie in the paper's [{lo}, {hi}] s, got {self.swing_time}")
    for name in ("step_length", "desired_speed"):
      v = getattr(self, name)
      if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be positive, got {v}")
    v_high = rollout.S1_BOUNDS[1]
    if not math.isfinite(self.initial_speed) or not 0 <= self.initial_speed <= v_high:
      raise ValueError(f"initial_speed must lie in [0, {v_high}] m/s (inside the failure bounds), got {self.initial_speed}")
    if not isinstance(self.ankle_gain, (int, float)) or not math.isfinite(self.ankle_gain) or self.ankle_gain < 0:
      raise ValueError(f"ankle_gain must be >= 0, got {self.ankle_gain}")
    if self.gain_law not in robots.GAIN_LAW_NAMES:
      raise ValueError(f"gain_law: unknown {self.gain_law!r}; known: {', '.join(robots.GAIN_LAW_NAMES)}")
    for name in ("slope", "push", "lateral_push", "push_phase", "sensor_noise", "ground_height"):
      if not math.isfinite(getattr(self, name)):
        raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
    if not -MAX_SLOPE <= self.slope <= MAX_SLOPE:
      raise ValueError(f"slope must lie within ±{MAX_SLOPE:g} degrees, got {self.slope}")
    if not 0 <= self.push_phase <= 1:
      raise ValueError(f"push_phase must lie in [0, 1] (a fraction of the swing time), got {self.push_phase}")
    if self.sensor_noise < 0:
      raise ValueError(f"sensor_noise must be >= 0, got {self.sensor_noise}")
    if not 0 <= self.ground_height <= terrain.MAX_HEIGHT:
      raise ValueError(f"ground_height must lie in [0, {terrain.MAX_HEIGHT:g}] m, got {self.ground_height}")
    for name in ("push_stride", "noise_seed", "ground_seed"):
      if getattr(self, name) != int(getattr(self, name)) or getattr(self, name) < 0:
        raise ValueError(f"{name} must be a whole number >= 0, got {getattr(self, name)}")
    if self.frontal_plan not in FRONTAL_PLANS:
      raise ValueError(f"frontal_plan: unknown {self.frontal_plan!r}; known: {', '.join(FRONTAL_PLANS)}")
    if self.frontal_plan != "stride" and self.dims == 2:
      raise ValueError(f"frontal_plan: {self.robot!r} is planar (no frontal plane); a 3D robot's only")
    if self.lateral_push and self.dims == 2:
      raise ValueError(f"lateral_push: {self.robot!r} is planar (no sideways motion); a 3D robot's only")
    return self


def _stack(trees):
  """Stacks pytrees of host numbers into one pytree of float32 device arrays."""
  return jax.tree.map(lambda *xs: jnp.asarray(np.stack([np.asarray(x, np.float32) for x in xs])), *trees)


def build_batch(instances: Sequence[Instance], timestep: float | None = None,
                bounds=rollout.S1_BOUNDS) -> tuple[rollout.Env, float]:
  """(env with a leading batch axis, one entry per instance; the physics time step dt).

  Each distinct (robot, mass scale, length scale) is compiled once; instances gather from them.
  Gains are per instance (`Instance.gains`: the robot's, with the instance's ankle gain).
  `timestep`: the physics time step (s) of the whole batch; None: the scene's. `bounds`:
  (V_l, V_u, Z_l) of the failure region (eq. 3), the same for every instance.
  """
  if not instances:
    raise ValueError("no instances to run")
  robots.check_timestep(timestep)
  for inst in instances:
    inst.validate()
  if len({inst.dims for inst in instances}) > 1:
    raise ValueError("robot: planar and 3D robots cannot share a batch (their models differ in layout)")
  uneven = any(i.ground_height for i in instances)  # static: the whole batch on the planks, or none
  variants, index = {}, []
  for inst in instances:
    key = inst.variant
    if key not in variants:
      p = robots.get_robot(*key)
      variants[key] = (len(variants), robots.build_model(p, timestep, uneven), robots.geometry(p, xp=np))
    index.append(variants[key][0])
  index = np.asarray(index)
  _, models, geoms = zip(*variants.values())
  model = robots.stack_models([models[i] for i in index])
  field = lambda f, cast=float: np.asarray([cast(getattr(i, f)) for i in instances], np.float32)
  task = ctl.Task(swing_time=field("swing_time"), step_length=field("step_length"),
                  desired_speed=field("desired_speed"), initial_speed=field("initial_speed"),
                  ankle_control=field("ankle_control"))
  geom = jax.tree.map(lambda x: x[index], _stack(geoms))
  gains = _stack([inst.gains() for inst in instances])
  n = len(instances)
  perturb = None
  if any(i.perturbed for i in instances):  # static: undisturbed batches compile as before
    slope = np.radians(field("slope")).astype(np.float64)
    gravity = np.stack([-kin.G * np.sin(slope), np.zeros(n), -kin.G * np.cos(slope)], axis=1)
    model = model.replace(opt=model.opt.replace(gravity=jnp.asarray(gravity, jnp.float32)))
    perturb = rollout.Perturb(push=field("push"), lateral_push=field("lateral_push"), push_phase=field("push_phase"),
                              push_stride=field("push_stride", int).astype(np.int32),
                              noise=field("sensor_noise"), noise_seed=field("noise_seed", int).astype(np.int32),
                              ground=terrain.of(instances, np.float32))  # its boxes move with each walker
    perturb = jax.tree.map(jnp.asarray, perturb)
  env = rollout.Env(model=model, geom=geom, gains=gains, task=jax.tree.map(jnp.asarray, task),
                    bounds=make_bounds(instances[0].dims, bounds, n), perturb=perturb)
  return env, float(models[0].opt.timestep)


def make_bounds(dims: int, bounds, n: int, xp=jnp):
  """The failure region of `n` instances: eq. 3's (V_l, V_u, Z_l), and for a 3D robot the
  frontal plane's (`controller3d.FRONTAL_BOUNDS`)."""
  if dims == 3:
    return controller3d.Bounds3D(*(xp.full((n,), v, xp.float32) for v in (*bounds, *controller3d.FRONTAL_BOUNDS)))
  return rollout.Bounds(*(xp.full((n,), v, xp.float32) for v in bounds))


def heuristic_inputs(instances: Sequence[Instance], timestep: float | None = None):
  """(env, LIP parameters): the arguments of `rollout.simulate`'s function for the LIP
  heuristic, and the time step (`timestep` as in `build_batch`). On a 3D robot the controller's
  frontal formula places the foot sideways."""
  env, dt = build_batch(instances, timestep)
  coeffs = jnp.asarray([i.lip() for i in instances], jnp.float32)
  pp = jax.vmap(policies.lip_params)(env.geom, env.gains, env.task, coeffs)
  return (env, pp), dt


def run_heuristic(instances: Sequence[Instance], duration: float, record_every: int = 10,
                  timestep: float | None = None):
  """Walks every instance for `duration` s under the LIP foot-placement policy (S1 action).

  `timestep`: the physics time step (s); None: the scene's.

  Returns (list of per-instance metric dicts, Record series with a leading batch axis).
  """
  if not math.isfinite(duration) or duration <= 0:
    raise ValueError(f"duration must be positive, got {duration}")
  args, dt = heuristic_inputs(instances, timestep)
  n_steps = int(round(duration / dt))
  record_every = min(record_every, n_steps) if record_every else 0
  fn = rollout.simulate(ctl.FOOT_X, policies.lip_foot_placement, n_steps, record_every)
  sim, rec = fn(*args)
  metrics = rollout.summarize(jax.device_get(sim.metrics), dt)
  records = []
  for k, inst in enumerate(instances):
    r = results.metric_record(metrics, k)
    r.update(robot=inst.robot, mass_scale=inst.mass_scale, length_scale=inst.length_scale,
             **({"hip_spacing_scale": inst.hip_spacing_scale} if inst.dims == 3 else {}),
             swing_time=inst.swing_time, initial_speed=inst.initial_speed,
             ankle_control=inst.ankle_control, ankle_gain=inst.ankle_gain, duration_s=n_steps * dt,
             **{n: v for n, v in inst.record().items() if n == "gain_law" or n in PERTURB_DEFAULTS})
    records.append(r)
  return records, jax.device_get(rec)
