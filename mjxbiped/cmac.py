"""CMAC (Albus) tile coding of Q-factors over a box of continuous inputs and a discrete action.

Dense index arithmetic, no hash table: each tiling covers the box with a grid of tiles one
tile larger than the box in every dimension (room for its offset), so tiling t's tiles occupy
the index range [t · tiles, (t + 1) · tiles). The action is one more tiled input, measured in
action steps, with its own tile width: nearby actions share weights (a separate
table per action does not learn). The action's tile width may differ between tilings (a cycle
of widths: tiling t uses `action_tile[t % len]`), e.g. narrow tilings that tell actions apart
beside wide ones that share a weight across much of the action set, so that a failure lowers
many actions of that state at once (different tilings with different tile shapes: Sutton &
Barto 2018, §9.5.4). Q(s, a) is the sum of the active tiles' weights.

The update is the TD step of Fig. 3 as a gradient step: `jax.grad` of ½δ² with respect to the
gathered active weights (target under `stop_gradient`), turned into an update by an optax
transformation and scattered back, so inactive tiles are never touched.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax


class Spec(NamedTuple):
  """Static CMAC layout (hashable: part of the jitted program)."""

  low: tuple[float, ...]  # per continuous input; inputs are clipped to [low, high]
  high: tuple[float, ...]
  width: tuple[float, ...]  # tile width per input
  n_actions: int
  action_tile: tuple[int, ...]  # tile width along the action, in actions: tiling t's is [t % len]
  n_tilings: int

  @property
  def tiles(self) -> tuple[int, ...]:
    """Tiles across [low, high] per input."""
    return tuple(max(1, math.ceil((h - l) / w - 1e-9)) for l, h, w in zip(self.low, self.high, self.width))

  @property
  def shape(self) -> tuple[int, ...]:
    """Grid of one tiling: inputs' tiles + 1 each, then the action's."""
    return tuple(n + 1 for n in self.tiles) + (-(-self.n_actions // min(self.action_tile)) + 1,)

  @property
  def action_widths(self) -> np.ndarray:
    """(n_tilings,) float32: each tiling's tile width along the action."""
    return np.asarray([self.action_tile[t % len(self.action_tile)] for t in range(self.n_tilings)], np.float32)

  @property
  def tiles_per_tiling(self) -> int:
    return int(np.prod(self.shape))

  @property
  def size(self) -> int:
    return self.n_tilings * self.tiles_per_tiling


def make_spec(low: Sequence[float], high: Sequence[float], width: Sequence[float], n_actions: int,
              action_tile: int | Sequence[int], n_tilings: int) -> Spec:
  """Validated `Spec`; errors name the offending field. `action_tile`: one width for every
  tiling, or a cycle of widths over the tilings."""
  low, high, width = tuple(map(float, low)), tuple(map(float, high)), tuple(map(float, width))
  action_tile = (action_tile,) if isinstance(action_tile, (int, np.integer)) else tuple(action_tile)
  if not (len(low) == len(high) == len(width)) or not low:
    raise ValueError(f"cmac: low, high and width need one entry per input, got {len(low)}, {len(high)}, {len(width)}")
  for i, (lo, hi, w) in enumerate(zip(low, high, width)):
    if not (math.isfinite(lo) and math.isfinite(hi)):
      raise ValueError(f"cmac: input {i}: low and high must be finite, got {lo}, {hi}")
    if not hi > lo:
      raise ValueError(f"cmac: input {i}: high {hi} must exceed low {lo}")
    if not w > 0:
      raise ValueError(f"cmac: input {i}: tile width must be positive, got {w}")
  if n_actions < 1:
    raise ValueError(f"cmac: n_actions must be at least 1, got {n_actions}")
  if not action_tile or not all(isinstance(w, (int, np.integer)) and w >= 1 for w in action_tile):
    raise ValueError(f"cmac: action_tile must be one or more whole numbers >= 1, got {action_tile}")
  if n_tilings < 1:
    raise ValueError(f"cmac: n_tilings must be at least 1, got {n_tilings}")
  if len(action_tile) > n_tilings:
    raise ValueError(f"cmac: {len(action_tile)} action tile widths for {n_tilings} tilings")
  return Spec(low, high, width, int(n_actions), tuple(map(int, action_tile)), int(n_tilings))


def random_offsets(key, spec: Spec) -> jax.Array:
  """(n_tilings, inputs + 1) offsets in tile units, uniform in [0, 1): the seed's variation."""
  return jax.random.uniform(key, (spec.n_tilings, len(spec.tiles) + 1))


def regular_offsets(spec: Spec) -> jax.Array:
  """Albus/Sutton asymmetric offsets: tiling t shifted by t·(1, 3, 5, …)/n_tilings, mod 1."""
  k = np.arange(len(spec.tiles) + 1) * 2 + 1
  return jnp.asarray((np.arange(spec.n_tilings)[:, None] * k[None, :] / spec.n_tilings) % 1.0, jnp.float32)


def lattice_offsets(key, spec: Spec) -> jax.Array:
  """`regular_offsets` with the whole lattice shifted by one uniform draw from `key`, mod 1.

  Every tiling keeps its place relative to the others: with n_tilings a power of two each
  input's offsets are the n multiples of 1/n, so two inputs a given distance apart along one
  input share the same number of tiles (±1) wherever they lie (random offsets leave that to
  chance). The seed moves only where the tile edges fall.
  """
  return (regular_offsets(spec) + jax.random.uniform(key, (1, len(spec.tiles) + 1))) % 1.0


def indices(spec: Spec, offsets: jax.Array, x: jax.Array, action) -> jax.Array:
  """Active tile of each tiling for input `x` (inputs,) and action index: (n_tilings,) int32.

  Inputs outside the box are clipped to its edge tiles.
  """
  low, high, width = (jnp.asarray(v, jnp.float32) for v in (spec.low, spec.high, spec.width))
  scaled = (jnp.clip(x, low, high) - low) / width  # in tile units
  a = jnp.asarray(action, jnp.float32) / spec.action_widths  # (n_tilings,)
  coords = jnp.concatenate([jnp.broadcast_to(scaled, (spec.n_tilings, scaled.shape[0])), a[:, None]], axis=1)
  cells = jnp.floor(coords + offsets).astype(jnp.int32)  # (n_tilings, inputs + 1)
  cells = jnp.clip(cells, 0, jnp.asarray(spec.shape) - 1)
  flat = jnp.ravel_multi_index(tuple(cells.T), spec.shape, mode="clip")
  return flat + jnp.arange(spec.n_tilings, dtype=jnp.int32) * spec.tiles_per_tiling


def q_value(spec: Spec, weights, offsets, x, action):
  return weights[indices(spec, offsets, x, action)].sum()


def q_values(spec: Spec, weights, offsets, x) -> jax.Array:
  """Q(x, a) for every action a: (n_actions,).

  The action is the grid's last (contiguous) axis, so each tiling's weights for state `x`
  form one row of `shape[-1]` cells: gather those rows once, then pick each action's cell,
  rather than gathering n_actions × n_tilings scattered weights (this is the learner's
  per-physics-step cost).
  """
  n_cells = spec.shape[-1]
  rows = weights[indices(spec, offsets, x, 0)[:, None] + jnp.arange(n_cells)]  # (n_tilings, n_cells)
  a = jnp.arange(spec.n_actions, dtype=jnp.float32)[None, :] / spec.action_widths[:, None]
  cells = jnp.clip(jnp.floor(a + offsets[:, -1:]).astype(jnp.int32), 0, n_cells - 1)
  return jnp.take_along_axis(rows, cells, axis=1).T.sum(axis=-1)


def td_update(spec: Spec, optimizer: optax.GradientTransformation, weights, opt_state, offsets, x,
              action, target, apply=True):
  """One gradient step of ½(target − Q(x, a))² on the active weights only.

  Args:
    target: the TD target (r + γ max Q(x′, ·), or R_f on failure); held fixed.
    apply: traced bool; False leaves weights and optimiser state unchanged (for vmapped
      learners of which only some update this step).
  Returns:
    (weights, opt_state, δ = target − Q(x, a) before the update).
  """
  idx = indices(spec, offsets, x, action)
  active = weights[idx]
  target = jax.lax.stop_gradient(target)
  loss = lambda w: 0.5 * (target - w.sum()) ** 2
  grad = jax.grad(loss)(active)
  updates, new_state = optimizer.update(grad, opt_state, active)
  apply = jnp.asarray(apply)
  weights = weights.at[idx].add(jnp.where(apply, updates, 0.0))
  opt_state = jax.tree.map(lambda n, o: jnp.where(apply, n, o), new_state, opt_state)
  return weights, opt_state, target - active.sum()
