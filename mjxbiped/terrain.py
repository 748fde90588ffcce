"""Uneven ground: random steps along the walking direction, a row of boxes (planks).

The ground is flat up to `FLAT` m ahead of the start (the standing start and first strides),
then planks `PLANK` m long across the whole width, each top at a height drawn uniformly from
[0, h] by the walk's `ground_seed` (the same draws scaled by h, so a sweep over h walks one
ground shape at growing heights). Step edges are vertical, as a box's. The controller's
foot-contact test reads the foot's height above the plank under it (`height_at`), as the
robots' heel and toe force sensors would report contact; otherwise it is blind: it holds the
hip height and plans the swing over the flat floor it was designed for.

Boxes, not a height field: C MuJoCo's height-field contacts with the 1 cm foot spheres tilt
their normals by up to 8° on a flat field, enough to topple M2 within 2 s there, while sphere–
box contacts are exact in both engines. MJX tests each foot sphere against the nearest planks
only (`MAX_PAIRS`, its `max_geom_pairs`), so a long row costs little per step.
"""

from __future__ import annotations

import jax.numpy as jnp
import mujoco
import numpy as np

X0 = -1.0  # m: where the ground begins (behind the start at x = 0)
LENGTH = 150.0  # m: enough for 100 s at V_u of eq. 3 (1.3 m/s)
FLAT = 1.0  # m: flat ground before the first plank
PLANK = 0.2  # m: each plank's length (about a foot length of Spring Flamingo)
HALF_WIDTH = 1.0  # m: the planks' half-width (a 3D robot's sideways drift stays on them)
THICKNESS = 0.1  # m: each plank's depth below its top
MAX_HEIGHT = 0.1  # m: the highest step asked for (twice the swing foot's lift)
PLANKS = int(round((X0 + LENGTH - FLAT) / PLANK))  # after the flat stretch (box 0)
# Sphere–plank pairs MJX's narrow phase takes per step, nearest first: four planks per foot
# sphere of a 3D foot pair (eight spheres); one touches at most two.
MAX_PAIRS = 32


def profile(height: float, seed: int) -> np.ndarray:
  """The top heights (m) of the ground's boxes: the flat stretch (0), then each plank's."""
  return np.concatenate([[0.0], height * np.random.default_rng(seed).uniform(0.0, 1.0, PLANKS)])


def box_z(profiles) -> np.ndarray:
  """Profiles (..., PLANKS + 1) as the boxes' centre heights."""
  return np.asarray(profiles) - THICKNESS / 2


def geom_ids(model) -> np.ndarray:
  """The ground boxes' geom ids in a model built with `add_to`, in `profile`'s order."""
  return np.asarray([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"ground_{k}") for k in range(PLANKS + 1)])


def check_duration(duration: float, v_high: float):
  """Refuses a walk on uneven ground that could outrun it at speed `v_high`."""
  if duration * v_high > X0 + LENGTH:
    raise ValueError(f"duration {duration:g} s: the uneven ground ends {X0 + LENGTH:g} m ahead, "
                     f"{(X0 + LENGTH) / v_high:.0f} s at the V_u bound ({v_high:g} m/s); walk it at most that long")


def add_to(spec: mujoco.MjSpec):
  """Adds the ground's boxes (flat, until their heights are set) to a scene spec, and takes the
  floor plane out of collision so that no foot touches both."""
  floor = spec.geom("floor")
  floor.conaffinity = 0
  floor.pos = [0, 0, -THICKNESS]  # drawn below the planks
  spans = [(X0, FLAT)] + [(FLAT + k * PLANK, FLAT + (k + 1) * PLANK) for k in range(PLANKS)]
  for k, (a, b) in enumerate(spans):
    spec.worldbody.add_geom(name=f"ground_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[(a + b) / 2, 0, -THICKNESS / 2],
                            size=[(b - a) / 2, HALF_WIDTH, THICKNESS / 2], contype=0, conaffinity=1,
                            rgba=[0.35, 0.4, 0.45, 1] if k % 2 else [0.3, 0.35, 0.4, 1])
  spec.add_numeric(name="max_geom_pairs", data=[MAX_PAIRS])


def height_at(heights, x):
  """The ground height under x: the top of the box below it (`profile`'s heights)."""
  k = jnp.clip(jnp.floor((x - FLAT) / PLANK).astype(jnp.int32) + 1, 0, PLANKS)
  return heights[k]
