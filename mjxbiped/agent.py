"""Q-learning on a CMAC (paper Fig. 3), for any task with a box of continuous inputs and a
discrete action set; it knows nothing of bipeds.

Greedy with ties to the first action (optionally ε-greedy); every Q starts at 0, optimistic
since rewards are ≤ 0, or at a given initial Q. For a non-failure transition the TD target is
r + γ max_u′ Q(x′, u′); on failure it is R_f.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from mjxbiped import cmac


class Hyper(NamedTuple):
  """Hyperparameters, the same for every learner of a batch: static numbers (constants of the
  compiled program), from the learning configuration and the task's table row."""

  alpha: float  # step size; each of the n_tilings active weights moves by α δ / n_tilings
  gamma: float  # discount rate, in [0, 1)
  epsilon: float  # exploration probability (0: greedy)
  r_fail: float  # R_f, the failure reward (< 0)


class AgentState(NamedTuple):
  weights: jax.Array  # (spec.size,)
  opt_state: optax.OptState
  offsets: jax.Array  # (n_tilings, inputs + 1): this learner's tilings


def optimizer(spec: cmac.Spec, alpha) -> optax.GradientTransformation:
  """SGD with step α / n_tilings on the gathered active weights: Q(x, a) moves by α δ."""
  return optax.sgd(jnp.float32(alpha) / spec.n_tilings)  # in float32, as the weights


OFFSETS = {"random": cmac.random_offsets, "lattice": cmac.lattice_offsets}


def init(spec: cmac.Spec, key, alpha, offsets: str = "lattice", initial_q: float = 0.0) -> AgentState:
  """Weights that sum to `initial_q` for every (x, a); tiling offsets drawn from `key` (the
  seed's variation) by `OFFSETS[offsets]`."""
  offsets = OFFSETS[offsets](key, spec)
  opt_state = optimizer(spec, alpha).init(jnp.zeros(spec.n_tilings))
  return AgentState(jnp.full(spec.size, initial_q / spec.n_tilings, jnp.float32), opt_state, offsets)


def q(spec: cmac.Spec, state: AgentState, x) -> jax.Array:
  """Q(x, ·) over the whole action set: (n_actions,)."""
  return cmac.q_values(spec, state.weights, state.offsets, x)


def act(q_x, epsilon, key) -> jax.Array:
  """Greedy action index for Q-values `q_x` (ties to the first) or, with probability ε, a
  uniform one."""
  k_explore, k_action = jax.random.split(key)
  explore = jax.random.uniform(k_explore) < epsilon
  uniform = jax.random.randint(k_action, (), 0, q_x.shape[-1])
  return jnp.where(explore, uniform, jnp.argmax(q_x)).astype(jnp.int32)


def target(hyper: Hyper, reward, q_next, failed) -> jax.Array:
  """TD target from Q(x′, ·) = `q_next`: R_f on failure, else r + γ max_u′ Q(x′, u′)."""
  return jnp.where(failed, hyper.r_fail, reward + hyper.gamma * q_next.max())


def learn(spec: cmac.Spec, state: AgentState, hyper: Hyper, x, action, tgt, apply) -> tuple[AgentState, jax.Array]:
  """One TD update of Q(x, action) towards `tgt` where `apply`. Returns (state, δ)."""
  weights, opt_state, delta = cmac.td_update(spec, optimizer(spec, hyper.alpha), state.weights,
                                             state.opt_state, state.offsets, x, action, tgt, apply)
  return state._replace(weights=weights, opt_state=opt_state), delta
