"""The Q-learner of Fig. 3 on a CMAC: TD targets and updates for the delayed (eq. 3), myopic
(eq. 7) and failure rewards against hand computations; greedy and ε-greedy action choice;
initial state."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxbiped import agent, cmac

LAYOUT = cmac.make_spec((-0.1, -0.1, 0.0), (1.3, 0.3, 0.5), (0.5, 0.1, 1.0), 21, 14, 16)  # S1's layout
# Two stride states more than one ẋ⁺ tile (0.5 m/s) apart: they share no tile, so updating
# one leaves the other's Q-values alone.
X = jnp.asarray([0.2, 0.05, 0.25])
X_NEXT = jnp.asarray([0.9, 0.05, 0.25])
A = 4

target_fn = jax.jit(lambda spec, state, hp, r, x, failed: agent.target(hp, r, agent.q(spec, state, x), failed),
                    static_argnums=0)
learn_fn = jax.jit(agent.learn, static_argnums=0)
q_fn = jax.jit(cmac.q_values, static_argnums=0)
act_fn = jax.jit(jax.vmap(lambda spec, state, x, eps, key: agent.act(agent.q(spec, state, x), eps, key),
                          in_axes=(None, None, None, None, 0)), static_argnums=0)


def hyper(alpha=0.5, gamma=0.9, epsilon=0.0, r_fail=-1.0):
  return agent.Hyper(alpha=alpha, gamma=gamma, epsilon=epsilon, r_fail=r_fail)


def q(state, x):
  return np.asarray(q_fn(LAYOUT, state.weights, state.offsets, x))


def set_q(state, x, a, value):
  """Q(x, a) ← value with one α = 1 update (the target is reached exactly)."""
  state, _ = learn_fn(LAYOUT, state, hyper(alpha=1.0), x, a, jnp.float32(value), True)
  np.testing.assert_allclose(q(state, x)[a], value, atol=1e-6)
  return state


@pytest.fixture(scope="module")
def prepared():
  """Q(x′, 10) = 0.8 (the max over x′'s actions: neighbours share only some of its tiles, each
  0.8 / 16, and the rest are 0) and Q(x, A) = −0.3."""
  state = agent.init(LAYOUT, jax.random.key(0), 0.5)
  state = set_q(state, X_NEXT, 10, 0.8)
  assert np.all(q(state, X) == 0.0)  # no tile shared with x′
  state = set_q(state, X, A, -0.3)
  qn = q(state, X_NEXT)
  np.testing.assert_allclose(qn.max(), 0.8, atol=1e-6)
  assert np.all(qn >= 0) and qn[0] < 0.8  # action 0 is 10 actions from 10: fewer shared tiles
  return state


def check_update(state, hp, tgt, want_delta, want_q):
  new, delta = learn_fn(LAYOUT, state, hp, X, A, tgt, True)
  np.testing.assert_allclose(float(delta), want_delta, atol=1e-6)
  np.testing.assert_allclose(q(new, X)[A], want_q, atol=1e-6)
  np.testing.assert_array_equal(q(new, X_NEXT), q(state, X_NEXT))  # x′ untouched
  return new


def test_delayed_reward(prepared):
  """Eq. 3: r = 0 until failure, γ = 0.9."""
  hp = hyper(alpha=0.5, gamma=0.9)
  tgt = target_fn(LAYOUT, prepared, hp, jnp.float32(0.0), X_NEXT, False)
  # target = r + γ max_u′ Q(x′, u′) = 0 + 0.9 × 0.8 = 0.72
  np.testing.assert_allclose(float(tgt), 0.72, atol=1e-6)
  # δ = 0.72 − Q(x, A) = 0.72 − (−0.3) = 1.02;  Q(x, A) ← −0.3 + α δ = −0.3 + 0.5 × 1.02 = 0.21
  check_update(prepared, hp, tgt, 1.02, 0.21)


def test_delayed_reward_alpha_one(prepared):
  hp = hyper(alpha=1.0, gamma=0.9)
  tgt = target_fn(LAYOUT, prepared, hp, jnp.float32(0.0), X_NEXT, False)
  # α = 1: Q(x, A) becomes the target 0.72; δ = 0.72 + 0.3 = 1.02.
  check_update(prepared, hp, tgt, 1.02, 0.72)


def test_myopic_reward(prepared):
  """Eq. 7: r = −K_r |ẋ′ − ẋ_d| with γ = 0 (S3): the next state's Q-values do not count."""
  k_r, speed, desired = 0.5, 0.9, 0.7
  reward = -k_r * abs(speed - desired)  # −0.5 × |0.9 − 0.7| = −0.1
  np.testing.assert_allclose(reward, -0.1)
  hp = hyper(alpha=0.5, gamma=0.0)
  tgt = target_fn(LAYOUT, prepared, hp, jnp.float32(reward), X_NEXT, False)
  # target = −0.1 + 0 × 0.8 = −0.1
  np.testing.assert_allclose(float(tgt), -0.1, atol=1e-6)
  # δ = −0.1 − (−0.3) = 0.2;  Q(x, A) ← −0.3 + 0.5 × 0.2 = −0.2
  check_update(prepared, hp, tgt, 0.2, -0.2)


def test_failure(prepared):
  """On failure the target is R_f, whatever the reward and the next state's Q-values."""
  for gamma, reward in ((0.9, 0.0), (0.0, -0.1)):
    hp = hyper(alpha=0.5, gamma=gamma, r_fail=-1.0)
    tgt = target_fn(LAYOUT, prepared, hp, jnp.float32(reward), X_NEXT, True)
    np.testing.assert_allclose(float(tgt), -1.0)
    # δ = −1 − (−0.3) = −0.7;  Q(x, A) ← −0.3 + 0.5 × (−0.7) = −0.65
    check_update(prepared, hp, tgt, -0.7, -0.65)


def test_learn_not_applied(prepared):
  hp = hyper(alpha=0.5)
  new, delta = learn_fn(LAYOUT, prepared, hp, X, A, jnp.float32(-1.0), False)
  np.testing.assert_array_equal(np.asarray(new.weights), np.asarray(prepared.weights))
  np.testing.assert_allclose(float(delta), -0.7, atol=1e-6)  # δ is still reported


def test_generalisation_to_other_actions(prepared):
  """Q(x, A) = −0.3 spreads −0.3/16 to each tile: an action sharing s of the 16 tiles has
  Q = −0.3 s / 16, and actions ≥ 14 away (one action tile) keep 0."""
  idx = jax.vmap(lambda a: cmac.indices(LAYOUT, prepared.offsets, X, a))(jnp.arange(21))
  shared = np.asarray((idx == idx[A]).sum(axis=1))
  np.testing.assert_allclose(q(prepared, X), -0.3 * shared / 16, atol=1e-6)
  assert np.all(q(prepared, X)[A + 14:] == 0.0)


# --- acting -----------------------------------------------------------------------------------

KEYS = jax.random.split(jax.random.key(1), 4000)


def test_greedy_ties_to_first_action():
  state = agent.init(LAYOUT, jax.random.key(2), 1.0)
  acts = np.asarray(act_fn(LAYOUT, state, X, jnp.float32(0.0), KEYS[:200]))
  assert np.all(acts == 0)


def test_greedy_after_lowering_the_first_actions():
  # With one action per action tile, actions share no weights: lowering Q(x, 0..k) leaves
  # actions k+1.. at 0, the max, and the first of them is chosen.
  spec = cmac.make_spec(LAYOUT.low, LAYOUT.high, LAYOUT.width, 21, 1, 16)
  state = agent.init(spec, jax.random.key(3), 1.0)
  hp = hyper(alpha=1.0)
  for k in range(4):
    state, _ = learn_fn(spec, state, hp, X, k, jnp.float32(-0.5), True)
    qs = np.asarray(q_fn(spec, state.weights, state.offsets, X))
    np.testing.assert_allclose(qs[: k + 1], -0.5, atol=1e-6)
    assert np.all(qs[k + 1:] == 0.0)
    acts = np.asarray(act_fn(spec, state, X, jnp.float32(0.0), KEYS[:50]))
    assert np.all(acts == k + 1)


def test_greedy_is_first_maximiser_with_shared_tiles():
  # S1's layout: lowering Q(x, 0..k) also lowers its neighbours by their shared tiles; the
  # greedy action is the first whose Q equals the max (0, for actions ≥ 14 tiles away).
  state = agent.init(LAYOUT, jax.random.key(4), 1.0)
  hp = hyper(alpha=1.0)
  for k in range(6):
    state, _ = learn_fn(LAYOUT, state, hp, X, k, jnp.float32(-0.5), True)
    qs = q(state, X)
    a = int(act_fn(LAYOUT, state, X, jnp.float32(0.0), KEYS[:1])[0])
    assert qs[a] == qs.max() and np.all(qs[:a] < qs.max()), (k, a, qs)
    assert a > k


def lowered_state():
  """A state whose greedy action at X is 7 (Q(x, 7) = 0.5 with one action per tile)."""
  spec = cmac.make_spec(LAYOUT.low, LAYOUT.high, LAYOUT.width, 21, 1, 16)
  state = agent.init(spec, jax.random.key(5), 1.0)
  state, _ = agent.learn(spec, state, hyper(alpha=1.0), X, 7, jnp.float32(0.5), True)
  return spec, state


def test_epsilon_zero_never_explores():
  spec, state = lowered_state()
  acts = np.asarray(jax.jit(jax.vmap(lambda key: agent.act(agent.q(spec, state, X), 0.0, key)))(KEYS))
  assert np.all(acts == 7)


def test_epsilon_one_is_uniform():
  spec, state = lowered_state()
  acts = np.asarray(jax.jit(jax.vmap(lambda key: agent.act(agent.q(spec, state, X), 1.0, key)))(KEYS))
  counts = np.bincount(acts, minlength=21)
  assert len(counts) == 21 and np.all(counts > 0), counts
  assert counts.max() <= 3 * counts.mean(), counts
  # Binomial(4000, 1/21) per action: mean 190, σ ≈ 13; the greedy action gets no extra share.
  assert np.all(np.abs(counts - 4000 / 21) < 6 * np.sqrt(4000 / 21)), counts


def test_epsilon_explores_that_often():
  spec, state = lowered_state()
  acts = np.asarray(jax.jit(jax.vmap(lambda key: agent.act(agent.q(spec, state, X), 0.3, key)))(KEYS))
  # Non-greedy with probability 0.3 × 20/21 (exploring may pick the greedy action too).
  np.testing.assert_allclose(np.mean(acts != 7), 0.3 * 20 / 21, atol=0.03)


# --- initial state ----------------------------------------------------------------------------


def test_init():
  a = agent.init(LAYOUT, jax.random.key(10), 0.5)
  b = agent.init(LAYOUT, jax.random.key(11), 0.5)
  a2 = agent.init(LAYOUT, jax.random.key(10), 0.5)
  assert a.weights.shape == (LAYOUT.size,) and a.weights.dtype == jnp.float32
  assert np.all(np.asarray(a.weights) == 0.0)
  assert a.offsets.shape == (16, 4)
  off_a, off_b = np.asarray(a.offsets), np.asarray(b.offsets)
  assert np.all((off_a >= 0) & (off_a < 1))
  assert not np.any(off_a == off_b)  # another key: other tilings (every entry differs)
  np.testing.assert_array_equal(off_a, np.asarray(a2.offsets))  # same key: the same tilings
  # By default the key shifts the regular lattice; "random" draws every tiling's offset.
  np.testing.assert_array_equal(off_a, np.asarray(cmac.lattice_offsets(jax.random.key(10), LAYOUT)))
  r = agent.init(LAYOUT, jax.random.key(10), 0.5, offsets="random")
  np.testing.assert_array_equal(np.asarray(r.offsets), np.asarray(cmac.random_offsets(jax.random.key(10), LAYOUT)))


def test_initial_q():
  # Every (x, a) starts at the given Q, and a tried action that did better is then the greedy
  # one (with 0 the untried ones would be: test_greedy_after_lowering_the_first_actions).
  spec = cmac.make_spec(LAYOUT.low, LAYOUT.high, LAYOUT.width, 21, 1, 16)
  state = agent.init(spec, jax.random.key(12), 1.0, initial_q=-0.2)
  np.testing.assert_allclose(np.asarray(q_fn(spec, state.weights, state.offsets, X)), -0.2, atol=1e-6)
  np.testing.assert_allclose(np.asarray(q_fn(spec, state.weights, state.offsets, X_NEXT)), -0.2, atol=1e-6)
  state, _ = learn_fn(spec, state, hyper(alpha=1.0), X, 5, jnp.float32(-0.05), True)
  state, _ = learn_fn(spec, state, hyper(alpha=1.0), X, 6, jnp.float32(-1.0), True)
  qs = np.asarray(q_fn(spec, state.weights, state.offsets, X))
  np.testing.assert_allclose(qs[[5, 6]], [-0.05, -1.0], atol=1e-6)
  np.testing.assert_allclose(np.delete(qs, [5, 6]), -0.2, atol=1e-6)
  assert np.all(np.asarray(act_fn(spec, state, X, jnp.float32(0.0), KEYS[:50])) == 5)


def test_init_under_vmap_over_seeds():
  keys = jax.vmap(lambda s: jax.random.fold_in(jax.random.key(0), s))(jnp.arange(3))
  states = jax.vmap(lambda k: agent.init(LAYOUT, k, 1.0))(keys)
  assert states.weights.shape == (3, LAYOUT.size)
  off = np.asarray(states.offsets)
  assert not np.array_equal(off[0], off[1]) and not np.array_equal(off[1], off[2])
  np.testing.assert_array_equal(off[1], np.asarray(agent.init(LAYOUT, keys[1], 1.0).offsets))
