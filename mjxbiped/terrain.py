"""Uneven ground: random steps along the walking direction, a row of boxes (planks).

The ground is planks `PLANK` m long across the whole width: flat up to `FLAT` m ahead of the
start (the standing start and first strides), then each top at a height drawn uniformly from
[0, h] by the walk's `ground_seed` (the same draws scaled by h, so a sweep over h walks one
ground shape at growing heights). Step edges are vertical, as a box's. The controller's
foot-contact test reads the foot's height above the plank under it (`height_at`), as the
robots' heel and toe force sensors would report contact; otherwise it is blind: it holds the
hip height and plans the swing over the flat floor it was designed for.

Boxes, not a height field: C MuJoCo's height-field contacts with the 1 cm foot spheres tilt
their normals by up to 8° on a flat field, enough to topple M2 within 2 s there, while sphere–
box contacts are exact in both engines. Only `WINDOW` planks exist, around the hip, each a mocap
body: before each physics step each takes the plank its slot holds now (`window`), so a box
leaves the ground behind the walker and reappears ahead (MJX tests every sphere against every
box: a whole row of 750 made a step 12× dearer). Where the ground is flat, one long box (the
floor box) stands in for the planks, since a foot resting across the joint of two boxes at one
height touches both, the one's edge with a tilted normal: the flat stretch is the floor box,
and on a flat ground (h = 0) the floor box follows the hip, so a walk there is one on the floor.

Each box reaches `OVERLAP` into its neighbours, so a step's riser is the higher plank's end,
OVERLAP past the nominal edge, and the ground's height at x is the highest box over it. Were
the boxes to abut, a foot sphere sunk by an impact beside a riser (M2's toe sinks 11 mm there)
would be nearer its plank's end, under the riser, than its top: both boxes would push it
sideways and friction would hold it in the joint through the swing.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

X0 = -1.0  # m: where the ground begins (behind the start at x = 0)
LENGTH = 150.0  # m: enough for 100 s at V_u of eq. 3 (1.3 m/s)
FLAT = 1.0  # m: flat up to here
PLANK = 0.2  # m: each plank's length (about a foot length of Spring Flamingo)
HALF_WIDTH = 1.0  # m: the planks' half-width (a 3D robot's sideways drift stays on them)
THICKNESS = 0.1  # m: each plank's depth below its top
MAX_HEIGHT = 0.1  # m: the highest step asked for (twice the swing foot's lift)
PLANKS = int(round(LENGTH / PLANK))
WINDOW = 8  # planks: the hip's, 3 behind and 4 ahead (0.6 m behind, 0.8 m ahead at least: beyond a foot's reach)
BEHIND = 3
FLOOR_HALF = (FLAT - X0) / 2  # m: the floor box's half-length, the flat stretch's
OVERLAP = 0.02  # m: each box reaches this far into its neighbours (twice a foot sphere's radius)
AWAY = -10.0  # m: the height of a box out of play


def profile(height: float, seed: int) -> np.ndarray:
  """The top heights (m) of the `PLANKS` planks, plank j over [X0 + j·PLANK, X0 + (j+1)·PLANK)."""
  z = height * np.random.default_rng(seed).uniform(0.0, 1.0, PLANKS)
  z[:int(round((FLAT - X0) / PLANK))] = 0.0
  return z


class Ground(NamedTuple):
  """Walkers' grounds, batched: their plank heights (`profile`) and whether each is flat (h = 0:
  the floor box alone, `window`), known when the batch is built rather than found each step."""

  heights: np.ndarray  # (n, PLANKS) m
  flat: np.ndarray  # (n,) bool


def of(instances, dtype=np.float64) -> Ground | None:
  """The grounds of `walk.Instance`s, or None where every one walks the floor plane."""
  if not any(i.ground_height for i in instances):
    return None
  heights = np.stack([profile(i.ground_height, i.ground_seed) for i in instances]).astype(dtype)
  return Ground(heights, np.asarray([not i.ground_height for i in instances]))


def of_one(instance) -> Ground | None:
  """One walk's ground (`Ground`'s fields unbatched), or None on the floor plane."""
  g = of([instance])
  return None if g is None else Ground(g.heights[0], g.flat[0])


def plank_of(x, xp=np):
  return xp.floor((x - X0) / PLANK).astype(xp.int32)


def height_at(heights, x, xp=np):
  """The ground height under x (`profile`'s heights): the highest top of the boxes over x, each
  plank's box reaching OVERLAP into its neighbours."""
  top = lambda at: heights[xp.clip(plank_of(at, xp), 0, PLANKS - 1)]
  return xp.maximum(top(x), xp.maximum(top(x - OVERLAP), top(x + OVERLAP)))


def window(heights, flat, hip_x, xp=np):
  """The boxes' centres (WINDOW + 1, 3) around the hip at x `hip_x` on one ground (`Ground`'s
  `heights` and `flat`): slot s < WINDOW holds the plank j ≡ s (mod WINDOW) among the WINDOW
  planks from BEHIND behind the hip's, so a slot moves only when its plank falls out of the
  window; planks over the flat stretch are out of play (AWAY). The last is the floor box: over
  the flat stretch, or under the hip where the whole ground is flat (then every plank is out of
  play)."""
  first = plank_of(hip_x, xp) - BEHIND
  j = first + (xp.arange(WINDOW) - first) % WINDOW
  top = heights[xp.clip(j, 0, PLANKS - 1)]
  z = xp.where((X0 + (j + 1) * PLANK <= FLAT + 1e-9) | flat, AWAY, top - THICKNESS / 2)
  x = X0 + (j + 0.5) * PLANK
  floor_x = xp.where(flat, hip_x, X0 + FLOOR_HALF)
  return xp.stack([xp.append(x, floor_x), xp.zeros(WINDOW + 1), xp.append(z, -THICKNESS / 2)], axis=-1)


def check_duration(duration: float, v_high: float):
  """Refuses a walk on uneven ground that could outrun it at speed `v_high`."""
  if duration * v_high > X0 + LENGTH - PLANK * WINDOW:
    raise ValueError(f"duration {duration:g} s: the uneven ground ends {X0 + LENGTH:g} m ahead, "
                     f"{(X0 + LENGTH - PLANK * WINDOW) / v_high:.0f} s at the V_u bound ({v_high:g} m/s); "
                     "walk it at most that long")


def add_to(spec: mujoco.MjSpec):
  """Adds the ground's boxes, mocap bodies 0 to WINDOW (`window`'s order, placed as for a flat
  ground at the start), to a scene spec, and takes the floor plane out of collision so that no
  foot touches both."""
  floor = spec.geom("floor")
  floor.conaffinity = 0
  floor.pos = [0, 0, -THICKNESS]  # drawn below the planks
  for s, pos in enumerate(window(np.zeros(PLANKS), True, 0.0)):
    half = (PLANK / 2 if s < WINDOW else FLOOR_HALF) + OVERLAP
    box = spec.worldbody.add_body(name=f"ground_{s}", mocap=True, pos=pos.tolist())
    box.add_geom(name=f"ground_{s}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, HALF_WIDTH, THICKNESS / 2],
                 contype=0, conaffinity=1, rgba=[0.35, 0.4, 0.45, 1] if s % 2 else [0.3, 0.35, 0.4, 1])
