"""CMAC tile coding: indices against an independent numpy tile coder, generalisation across
nearby states and actions, Q-values, the TD step against numpy, layout validation, and
jit + vmap over learners without recompiling."""

import math
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mjxbiped import cmac

S1 = dict(low=(-0.1, -0.1, 0.0), high=(1.3, 0.3, 0.5), width=(0.5, 0.1, 1.0), n_actions=21, action_tile=14,
          n_tilings=16)
LAYOUTS = {
    "s1": S1,
    "s1_fine": dict(S1, width=(0.1, 0.05, 0.25), action_tile=3, n_tilings=8),
    "s2_like": dict(low=(-0.1, -0.1, 0.0), high=(1.5, 0.3, 0.5), width=(0.25, 0.2, 0.5), n_actions=41,
                    action_tile=7, n_tilings=5),
    "1d_one_tiling": dict(low=(0.0,), high=(1.0,), width=(0.3,), n_actions=4, action_tile=1, n_tilings=1),
    "2d_exact_fit": dict(low=(-1.0, 2.0), high=(1.0, 3.0), width=(0.5, 0.25), n_actions=9, action_tile=9,
                         n_tilings=32),
    # Action tile widths cycling over the tilings (the swing-sweep preset's kind of layout).
    "s1_mixed_actions": dict(S1, width=(0.25, 0.05, 1.0), action_tile=(6, 21), n_tilings=32),
    "s2_three_widths": dict(low=(-0.1, -0.1, 0.0), high=(1.5, 0.3, 0.5), width=(0.25, 0.2, 0.5), n_actions=41,
                            action_tile=(4, 9, 41), n_tilings=7),
}


def spec_of(name):
  return cmac.make_spec(**LAYOUTS[name])


# --- an independent tile coder -------------------------------------------------------------


def np_grid_shape(spec):
  """Tiles per input: ceil(range / width) (at least 1), plus one for the offset; then the action's."""
  shape = []
  for lo, hi, w in zip(spec.low, spec.high, spec.width):
    shape.append(max(1, math.ceil((hi - lo) / w - 1e-9)) + 1)
  shape.append(math.ceil(spec.n_actions / min(spec.action_tile)) + 1)
  return tuple(shape)


def np_indices(spec, offsets, x, a):
  """Active tile per tiling, by loops over tilings and inputs, in float32 like the device."""
  f = np.float32
  shape = np_grid_shape(spec)
  per_tiling = int(np.prod(shape))
  offsets = np.asarray(offsets, np.float32)
  out = []
  for t in range(spec.n_tilings):
    cell = []
    for k, (lo, hi, w) in enumerate(zip(spec.low, spec.high, spec.width)):
      u = (np.clip(f(x[k]), f(lo), f(hi)) - f(lo)) / f(w)
      cell.append(int(np.floor(f(u) + offsets[t, k])))
    width_a = spec.action_tile[t % len(spec.action_tile)]  # the widths cycle over the tilings
    cell.append(int(np.floor(f(f(a) / f(width_a)) + offsets[t, -1])))
    cell = [min(max(c, 0), n - 1) for c, n in zip(cell, shape)]
    flat = 0
    for c, n in zip(cell, shape):  # C order: the last axis varies fastest
      flat = flat * n + c
    out.append(flat + t * per_tiling)
  return np.asarray(out)


def sample_inputs(spec, rng, n):
  """Points inside the box, on its faces and corners, and outside it (beyond each face)."""
  low, high = np.asarray(spec.low), np.asarray(spec.high)
  span = high - low
  inside = low + rng.uniform(size=(n, len(low))) * span
  faces = inside.copy()
  pick = rng.integers(0, 2, size=faces.shape).astype(bool)
  faces = np.where(pick, np.where(rng.integers(0, 2, size=faces.shape).astype(bool), low, high), faces)
  corners = np.where(rng.integers(0, 2, size=(n, len(low))).astype(bool), low, high)
  outside = low + rng.uniform(-1.5, 2.5, size=(n, len(low))) * span
  # Tile boundaries of a zero offset: x = low + j * width exactly.
  width = np.asarray(spec.width)
  j = rng.integers(0, np.ceil(span / width).astype(int) + 1, size=(n, len(low)))
  on_grid = np.minimum(low + j * width, high)
  xs = np.concatenate([inside, faces, corners, outside, on_grid]).astype(np.float32)
  actions = rng.integers(0, spec.n_actions, size=len(xs))
  m = min(len(xs), spec.n_actions)
  actions[:m] = np.arange(m)  # every action, given enough points
  return xs, actions


v_indices = jax.jit(jax.vmap(cmac.indices, in_axes=(None, None, 0, 0)), static_argnums=0)
j_q_value = jax.jit(cmac.q_value, static_argnums=0)
j_q_values = jax.jit(cmac.q_values, static_argnums=0)


def offsets_of(kind, spec, seed=0):
  if kind == "regular":
    return cmac.regular_offsets(spec)
  if kind == "zero":
    return jnp.zeros((spec.n_tilings, len(spec.low) + 1), jnp.float32)
  if kind == "lattice":
    return cmac.lattice_offsets(jax.random.key(seed), spec)
  return cmac.random_offsets(jax.random.key(seed), spec)


# --- indices ----------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_layout_sizes(layout):
  spec = spec_of(layout)
  assert spec.shape == np_grid_shape(spec)
  assert spec.tiles_per_tiling == int(np.prod(np_grid_shape(spec)))
  assert spec.size == spec.n_tilings * spec.tiles_per_tiling


def test_s1_layout_by_hand():
  spec = spec_of("s1")
  # ẋ⁺: 1.4 / 0.5 → 3 tiles; x_ha⁺: 0.4 / 0.1 → 4; l_step⁺: 0.5 / 1.0 → 1; +1 each for the offset.
  # Actions: 21 / 14 → 2 tiles, + 1. So 4·5·2·3 = 120 tiles per tiling, 16 tilings.
  assert spec.shape == (4, 5, 2, 3)
  assert spec.tiles_per_tiling == 120 and spec.size == 1920


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("kind", ["random", "lattice", "regular", "zero"])
def test_indices_match_numpy(layout, kind):
  spec = spec_of(layout)
  rng = np.random.default_rng(zlib.crc32(f"{layout}/{kind}".encode()))
  for seed in range(2 if kind in ("random", "lattice") else 1):
    offsets = offsets_of(kind, spec, seed)
    xs, actions = sample_inputs(spec, rng, 60)
    got = np.asarray(v_indices(spec, offsets, jnp.asarray(xs), jnp.asarray(actions)))
    want = np.stack([np_indices(spec, offsets, x, a) for x, a in zip(xs, actions)])
    assert got.dtype == np.int32
    mismatch = np.argwhere(got != want)
    assert mismatch.size == 0, (f"{len(mismatch)} mismatches, first at input {xs[mismatch[0][0]]}, "
                                f"action {actions[mismatch[0][0]]}, tiling {mismatch[0][1]}")

    assert np.all((got >= 0) & (got < spec.size))
    # Tiling t's tile lies in its own block [t · tiles, (t + 1) · tiles) ...
    assert np.array_equal(got // spec.tiles_per_tiling, np.broadcast_to(np.arange(spec.n_tilings), got.shape))
    # ... so no (x, a) activates a tile twice.
    assert all(len(set(row)) == spec.n_tilings for row in got)


@pytest.mark.parametrize("layout", ["s1", "2d_exact_fit"])
def test_outside_is_clipped_to_edge(layout):
  spec = spec_of(layout)
  offsets = offsets_of("random", spec, 3)
  rng = np.random.default_rng(1)
  xs, actions = sample_inputs(spec, rng, 50)
  clipped = np.clip(xs, np.asarray(spec.low, np.float32), np.asarray(spec.high, np.float32))
  a = jnp.asarray(actions)
  np.testing.assert_array_equal(v_indices(spec, offsets, jnp.asarray(xs), a),
                                v_indices(spec, offsets, jnp.asarray(clipped), a))


def test_regular_offsets():
  spec = spec_of("s1")
  off = np.asarray(cmac.regular_offsets(spec))
  assert off.shape == (16, 4)
  for t in range(16):
    for k in range(4):
      np.testing.assert_allclose(off[t, k], (t * (2 * k + 1) / 16) % 1.0, atol=1e-7)
  assert np.all((off >= 0) & (off < 1))


def test_random_offsets_in_unit_interval():
  spec = spec_of("s1")
  off = np.asarray(cmac.random_offsets(jax.random.key(0), spec))
  assert off.shape == (16, 4) and np.all((off >= 0) & (off < 1))


def test_lattice_offsets_are_the_regular_ones_shifted():
  spec = spec_of("s1")
  reg = np.asarray(cmac.regular_offsets(spec), np.float64)
  a, b = (np.asarray(cmac.lattice_offsets(jax.random.key(k), spec), np.float64) for k in (0, 1))
  assert a.shape == (16, 4) and np.all((a >= 0) & (a < 1))
  for off in (a, b):
    shift = off - reg  # one shift per input, the same for every tiling (mod 1)
    np.testing.assert_allclose((shift - shift[0] + 0.5) % 1.0 - 0.5, 0.0, atol=1e-6)
  assert not np.allclose(a, b)  # another seed, another shift
  np.testing.assert_array_equal(a, np.asarray(cmac.lattice_offsets(jax.random.key(0), spec)))


# --- generalisation ---------------------------------------------------------------------------


def shared_fraction(spec, offsets, xs, a, ys, b):
  """Per pair: the fraction of tilings in which (x, a) and (y, b) activate the same tile."""
  i = np.asarray(v_indices(spec, offsets, jnp.asarray(xs, jnp.float32), jnp.asarray(a)))
  j = np.asarray(v_indices(spec, offsets, jnp.asarray(ys, jnp.float32), jnp.asarray(b)))
  return (i == j).mean(axis=1)


def interior_points(spec, rng, n, margin):
  low, high = np.asarray(spec.low), np.asarray(spec.high)
  return low + margin + rng.uniform(size=(n, len(low))) * (high - low - 2 * margin)


@pytest.mark.parametrize("kind", ["random", "lattice", "regular"])
def test_nearby_states_share_tiles(kind):
  spec = spec_of("s1")
  width = np.asarray(spec.width)
  rng = np.random.default_rng(2)
  n = 400
  for seed in range(3):
    offsets = offsets_of(kind, spec, seed)
    xs = interior_points(spec, rng, n, margin=0.3 * width)
    a = rng.integers(0, spec.n_actions, n)
    # The same point shares every tile.
    assert np.all(shared_fraction(spec, offsets, xs, a, xs, a) == 1.0)
    for k in range(3):
      # A shift of 1 % of a tile width: each tiling keeps its tile unless a boundary falls in between.
      ys = xs.copy()
      ys[:, k] += 0.01 * width[k]
      assert shared_fraction(spec, offsets, xs, a, ys, a).mean() >= 0.8
  # With random offsets and uniform points, a shift of f tile widths keeps each tile with
  # probability 1 − f: the overlap falls off linearly (8000 tiling pairs: σ ≈ 0.005).
  if kind == "random":
    offsets = offsets_of(kind, spec, 7)
    for k in range(2):
      for f in (0.25, 0.5, 0.75):
        xs = interior_points(spec, rng, n, margin=0.0)
        xs[:, k] = spec.low[k] + rng.uniform(size=n) * (spec.high[k] - spec.low[k] - f * width[k])
        ys = xs.copy()
        ys[:, k] += f * width[k]  # still inside the box: no clipping
        np.testing.assert_allclose(shared_fraction(spec, offsets, xs, a, ys, a).mean(), 1 - f, atol=0.03)


def test_lattice_shares_tiles_evenly():
  """With lattice offsets each input's 16 offsets are the 16 multiples of 1/16 (shifted), so a
  move of f tile widths along one input keeps 16 − ⌈16 f⌉ or 16 − ⌊16 f⌋ tiles wherever the
  point lies and whatever the seed. Random offsets leave the count to chance."""
  spec = spec_of("s1")
  width = np.asarray(spec.width)
  rng = np.random.default_rng(8)
  n, f = 400, 0.3  # 16 f = 4.8: 11 or 12 tiles kept
  spread = {}
  for kind in ("lattice", "random"):
    kept = []
    for seed in range(4):
      offsets = offsets_of(kind, spec, seed)
      for k in range(2):
        xs = interior_points(spec, rng, n, margin=0.0)
        xs[:, k] = spec.low[k] + rng.uniform(size=n) * (spec.high[k] - spec.low[k] - f * width[k])
        ys = xs.copy()
        ys[:, k] += f * width[k]
        a = rng.integers(0, spec.n_actions, n)
        kept.append(np.rint(16 * shared_fraction(spec, offsets, xs, a, ys, a)))
    spread[kind] = set(np.concatenate(kept).astype(int).tolist())
  assert spread["lattice"] == {11, 12}, spread
  assert len(spread["random"]) > 3, spread


@pytest.mark.parametrize("kind", ["random", "lattice", "regular"])
def test_distant_states_share_nothing(kind):
  spec = spec_of("s1")
  width = np.asarray(spec.width)
  low, high = np.asarray(spec.low), np.asarray(spec.high)
  rng = np.random.default_rng(3)
  n = 300
  for seed in range(3):
    offsets = offsets_of(kind, spec, seed)
    for k in range(2):  # ẋ⁺ and x_ha⁺ (l_step⁺'s box is half a tile: no two points are far)
      # Offsets lie in [0, 1) tile units, so points more than one tile width apart in one input
      # fall in different tiles of every tiling.
      gap = width[k] * rng.uniform(1.0001, 2.0, n)
      xs = interior_points(spec, rng, n, margin=0.0)
      xs[:, k] = low[k] + rng.uniform(size=n) * (high[k] - low[k] - gap)
      ys = xs.copy()
      ys[:, k] += gap
      assert np.all(ys[:, k] <= high[k])
      a = rng.integers(0, spec.n_actions, n)
      assert np.all(shared_fraction(spec, offsets, xs, a, ys, a) == 0.0)


@pytest.mark.parametrize("kind", ["random", "lattice", "regular"])
def test_actions_generalise(kind):
  spec = spec_of("s1")  # 21 actions, action tile 14
  rng = np.random.default_rng(4)
  n = 400
  fracs = []
  for seed in range(4):
    offsets = offsets_of(kind, spec, seed)
    xs = interior_points(spec, rng, n, margin=0.0)
    a = rng.integers(0, spec.n_actions - 1, n)
    # Neighbouring actions: 1/14 of a tile apart, most tilings share the tile.
    fracs.append(shared_fraction(spec, offsets, xs, a, xs, a + 1).mean())
    # Actions ≥ one action tile apart never share.
    (w,) = spec.action_tile
    a = rng.integers(0, spec.n_actions - w, n)
    b = np.minimum(a + rng.integers(w, spec.n_actions, n), spec.n_actions - 1)
    assert np.all(b - a >= w)
    assert np.all(shared_fraction(spec, offsets, xs, a, xs, b) == 0.0)
  assert min(fracs) >= 0.8, fracs
  if kind == "random":
    np.testing.assert_allclose(np.mean(fracs), 1 - 1 / 14, atol=0.03)


def test_action_widths_cycle_over_tilings():
  """Action tiles 6 and 21 wide on alternate tilings: actions 6 or more apart share only wide
  (odd) tilings, and under lattice offsets (the odd tilings' 16 offsets 1/16 apart) a distance
  of d actions keeps 16 (1 − d/21) of them, ±1, wherever the pair lies."""
  spec = spec_of("s1_mixed_actions")
  np.testing.assert_array_equal(spec.action_widths, [6, 21] * 16)
  rng = np.random.default_rng(12)
  n = 200
  for seed in range(3):
    offsets = offsets_of("lattice", spec, seed)
    xs = interior_points(spec, rng, n, margin=0.0)
    for d in (6, 10, 15, 20):
      a = rng.integers(0, spec.n_actions - d, n)
      i = np.asarray(v_indices(spec, offsets, jnp.asarray(xs, jnp.float32), jnp.asarray(a)))
      j = np.asarray(v_indices(spec, offsets, jnp.asarray(xs, jnp.float32), jnp.asarray(a + d)))
      same = i == j
      assert not same[:, 0::2].any()  # 6 wide: d ≥ 6 actions never share
      kept = same[:, 1::2].sum(axis=1)
      assert np.all(np.abs(kept - 16 * (1 - d / 21)) <= 1), (d, np.unique(kept))


def test_separate_action_columns_with_action_tile_one():
  spec = cmac.make_spec(S1["low"], S1["high"], S1["width"], 21, 1, 16)
  offsets = offsets_of("random", spec, 0)
  x = jnp.asarray([0.6, 0.1, 0.2])
  idx = np.asarray(jax.vmap(lambda a: cmac.indices(spec, offsets, x, a))(jnp.arange(21)))
  assert len(np.unique(idx)) == idx.size  # no two actions share any tile


# --- Q-values and the TD step ------------------------------------------------------------------


def random_setup(spec, seed):
  k_off, k_w = jax.random.split(jax.random.key(seed))
  offsets = cmac.random_offsets(k_off, spec)
  weights = jax.random.normal(k_w, (spec.size,), jnp.float32)
  return offsets, weights


@pytest.mark.parametrize("layout", ["s1", "s2_like", "1d_one_tiling"])
def test_q_values(layout):
  spec = spec_of(layout)
  offsets, weights = random_setup(spec, 5)
  rng = np.random.default_rng(5)
  xs, _ = sample_inputs(spec, rng, 5)
  w = np.asarray(weights)
  for x in xs:
    q = np.asarray(j_q_values(spec, weights, offsets, jnp.asarray(x)))
    assert q.shape == (spec.n_actions,)
    each = np.asarray([j_q_value(spec, weights, offsets, jnp.asarray(x), a) for a in range(spec.n_actions)])
    np.testing.assert_allclose(q, each, rtol=1e-6, atol=1e-6)
    by_numpy = np.asarray([w[np_indices(spec, offsets, x, a)].astype(np.float64).sum()
                           for a in range(spec.n_actions)])
    np.testing.assert_allclose(q, by_numpy, rtol=1e-5, atol=1e-5)


def np_q(spec, w, offsets, x, a):
  return float(np.asarray(w, np.float64)[np_indices(spec, offsets, x, a)].sum())


@pytest.mark.parametrize("alpha", [1.0, 0.5, 0.1])
@pytest.mark.parametrize("layout", ["s1", "s2_like"])
def test_td_update(layout, alpha):
  spec = spec_of(layout)
  offsets, weights = random_setup(spec, 6)
  opt = optax.sgd(alpha / spec.n_tilings)  # as agent.optimizer
  state = opt.init(jnp.zeros(spec.n_tilings))
  step = jax.jit(cmac.td_update, static_argnums=(0, 1))
  rng = np.random.default_rng(6)
  xs, actions = sample_inputs(spec, rng, 4)
  w_old = np.asarray(weights)
  for x, a in zip(xs, actions):
    target = float(rng.normal() * 3)
    q_before = np_q(spec, w_old, offsets, x, a)
    active = np_indices(spec, offsets, x, a)
    w, s, delta = step(spec, opt, weights, state, offsets, jnp.asarray(x), a, jnp.float32(target))
    w = np.asarray(w)
    np.testing.assert_allclose(float(delta), target - q_before, atol=1e-5)
    # Q(x, a) moves by α δ: each of the n_tilings active weights by α δ / n_tilings.
    np.testing.assert_allclose(np_q(spec, w, offsets, x, a), q_before + alpha * (target - q_before), atol=1e-5)
    if alpha == 1.0:
      np.testing.assert_allclose(np_q(spec, w, offsets, x, a), target, atol=1e-5)
    np.testing.assert_allclose(w[active] - w_old[active], alpha * (target - q_before) / spec.n_tilings, atol=1e-6)
    # Only the active tiles change.
    np.testing.assert_array_equal(np.flatnonzero(w != w_old), np.sort(active))
    # apply=False changes nothing, and still reports δ.
    w_off, s_off, delta_off = step(spec, opt, weights, state, offsets, jnp.asarray(x), a, jnp.float32(target),
                                   jnp.bool_(False))
    np.testing.assert_array_equal(np.asarray(w_off), w_old)
    np.testing.assert_array_equal(float(delta_off), float(delta))


def test_apply_false_keeps_optimizer_state():
  """With a stateful optimiser, apply=False leaves its state (e.g. Adam's count) untouched."""
  spec = spec_of("s1")
  offsets, weights = random_setup(spec, 8)
  opt = optax.adam(0.1)
  state = opt.init(jnp.zeros(spec.n_tilings))
  x = jnp.asarray([0.5, 0.0, 0.2])
  _, s_on, _ = cmac.td_update(spec, opt, weights, state, offsets, x, 3, 1.0, True)
  w_off, s_off, _ = cmac.td_update(spec, opt, weights, state, offsets, x, 3, 1.0, False)
  np.testing.assert_array_equal(np.asarray(w_off), np.asarray(weights))
  for a, b in zip(jax.tree.leaves(s_off), jax.tree.leaves(state)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  assert int(s_on[0].count) == 1 and int(s_off[0].count) == 0


def test_update_generalises_to_neighbours_only():
  """An update at (x, a) moves Q at a nearby (x, a) by the shared share of α δ, and not at a far one."""
  spec = spec_of("s1")
  offsets = cmac.random_offsets(jax.random.key(9), spec)
  weights = jnp.zeros(spec.size)
  opt = optax.sgd(1.0 / spec.n_tilings)
  x, near, far = np.asarray([0.5, 0.1, 0.2]), np.asarray([0.52, 0.1, 0.2]), np.asarray([1.2, 0.1, 0.2])
  w, _, _ = cmac.td_update(spec, opt, weights, opt.init(jnp.zeros(16)), offsets, jnp.asarray(x), 5, -1.0)
  shared = np.mean(np_indices(spec, offsets, x, 5) == np_indices(spec, offsets, near, 6))
  np.testing.assert_allclose(np_q(spec, w, offsets, near, 6), -shared, atol=1e-6)
  assert shared > 0.5
  assert np_q(spec, w, offsets, far, 5) == 0.0


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize("change,needle", [
    (dict(high=(1.3, -0.1, 0.5)), "high"),
    (dict(high=(-0.1, 0.3, 0.5)), "high"),
    (dict(width=(0.5, 0.0, 1.0)), "width"),
    (dict(width=(0.5, 0.1, -1.0)), "width"),
    (dict(width=(0.5, float("nan"), 1.0)), "width"),
    (dict(n_actions=0), "n_actions"),
    (dict(action_tile=0), "action_tile"),
    (dict(action_tile=(6, 0)), "action_tile"),
    (dict(action_tile=()), "action_tile"),
    (dict(action_tile=(6, 2.5)), "action_tile"),
    (dict(action_tile=(6,) * 17), "17 action tile widths for 16 tilings"),
    (dict(n_tilings=0), "n_tilings"),
    (dict(n_tilings=-3), "n_tilings"),
    (dict(width=(0.5, 0.1)), "one entry per input"),
    (dict(low=(-0.1, -0.1)), "one entry per input"),
    (dict(low=(), high=(), width=()), "one entry per input"),
])
def test_make_spec_refuses(change, needle):
  with pytest.raises(ValueError, match=needle):
    cmac.make_spec(**dict(S1, **change))


@pytest.mark.parametrize("change", [dict(high=(math.inf, 0.3, 0.5)), dict(low=(-math.inf, -0.1, 0.0))])
def test_make_spec_refuses_infinite_bounds(change):
  """An infinite bound passes `high > low` but has no finite tiling (Spec.tiles overflows)."""
  with pytest.raises(ValueError, match="finite"):
    cmac.make_spec(**dict(S1, **change))


def test_make_spec_accepts_s1():
  spec = cmac.make_spec(**S1)
  assert spec == cmac.Spec((-0.1, -0.1, 0.0), (1.3, 0.3, 0.5), (0.5, 0.1, 1.0), 21, (14,), 16)
  hash(spec)  # static argument of jitted programs


# --- jit + vmap over learners -----------------------------------------------------------------


def test_jit_vmap_over_learners_without_recompiling():
  spec = spec_of("s1")
  n = 5
  opt = optax.sgd(0.5 / spec.n_tilings)
  traces = []

  def one(weights, opt_state, offsets, x, a, target, apply):
    w, s, d = cmac.td_update(spec, opt, weights, opt_state, offsets, x, a, target, apply)
    return w, s, d, cmac.q_values(spec, w, offsets, x)

  def counted(*args):
    traces.append(1)  # Python runs only while tracing
    return one(*args)

  batched = jax.jit(jax.vmap(counted))

  def inputs(seed):
    k = jax.random.split(jax.random.key(seed), 4)
    offsets = jax.vmap(lambda kk: cmac.random_offsets(kk, spec))(jax.random.split(k[0], n))
    weights = jax.random.normal(k[1], (n, spec.size))
    xs = jnp.asarray(np.random.default_rng(seed).uniform(spec.low, spec.high, (n, 3)), jnp.float32)
    acts = jax.random.randint(k[2], (n,), 0, spec.n_actions)
    targets = jax.random.normal(k[3], (n,))
    apply = jnp.arange(n) % 2 == 0
    state = jax.vmap(lambda _: opt.init(jnp.zeros(spec.n_tilings)))(jnp.arange(n))
    return weights, state, offsets, xs, acts, targets, apply

  for seed in (0, 1):
    args = inputs(seed)
    w, s, d, q = batched(*args)
    for i in range(n):
      one_args = jax.tree.map(lambda v: v[i], args)
      w1, _, d1, q1 = one(*one_args)
      np.testing.assert_allclose(np.asarray(w[i]), np.asarray(w1), atol=1e-6)
      np.testing.assert_allclose(float(d[i]), float(d1), atol=1e-6)
      np.testing.assert_allclose(np.asarray(q[i]), np.asarray(q1), atol=1e-5)
      if not bool(args[6][i]):
        np.testing.assert_array_equal(np.asarray(w[i]), np.asarray(args[0][i]))
  # Traced once: the second call, with new values of the same shapes, reuses the program.
  assert len(traces) == 1
  if hasattr(batched, "_cache_size"):
    assert batched._cache_size() == 1
