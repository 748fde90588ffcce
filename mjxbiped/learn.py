"""Learners: trials of walking with a CMAC Q-learner choosing the swing parameter per stride.

One learner runs trials in sequence (standing start at its initial speed; a trial ends at
failure or at the target of 100 s walking), keeping its CMAC across trials, until it reaches
the target or its trial limit (with `Config.target` "frozen": until a snapshot of its policy,
greedy and without updates, walks the target from every evaluation start; the snapshots walk
beside the learning trials). Everything per physics step is written for one learner and vmapped
over the batch; the host advances the batch in chunks of simulated time.

Learners that are done keep stepping (a vmapped batch cannot drop members) but their agent,
counters and curves are frozen; the host shrinks the batch to the learners still running when
that makes it a quarter of its size or less (`experiment.run`), and stops once every learner
is done.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import agent, cmac, controller3d
from mjxbiped import controller as ctl
from mjxbiped import robots, rollout, speed


@dataclasses.dataclass(frozen=True)
class Implementation:
  """One row of Tables II–IV."""

  action: str  # controller.FOOT_X or controller.SWING_TIME
  actions: tuple[float, ...]  # the discrete action set U
  bounds: tuple[float, float, float]  # V_l, V_u, Z_l
  r_fail: float
  gamma: float
  myopic: bool  # eq. 7 reward (−K_r |ẋ′ − ẋ_d|, γ 0) instead of eq. 3 (0)
  k_r: float = 0.0
  # ẋ_d follows a schedule (speed.py), is one more CMAC input, and eq. 7 rewards each action
  # against its own stride's ẋ_d (§VI.C: "varied for each step")
  commanded: bool = False


def _grid(lo, hi, step):
  return tuple(round(lo + i * step, 6) for i in range(int(round((hi - lo) / step)) + 1))


IMPLEMENTATIONS = {
    "s1": Implementation(ctl.FOOT_X, _grid(0.0, 0.20, 0.01), rollout.S1_BOUNDS, -1.0, 0.9, False),
    "s2": Implementation(ctl.SWING_TIME, _grid(0.20, 1.00, 0.02), (-0.1, 1.5, 0.5), -1.0, 0.9, False),
    "s3": Implementation(ctl.SWING_TIME, _grid(0.20, 1.00, 0.02), (-0.1, 1.3, 0.7), -1.0, 0.0, True, 0.5),
    "s3_speed": Implementation(ctl.SWING_TIME, _grid(0.20, 1.00, 0.02), (-0.1, 1.3, 0.7), -1.0, 0.0, True, 0.5,
                               commanded=True),
}


TARGETS = ("paper", "frozen")

# The frontal plane's learner on a 3D robot (controller3d): an outward correction to the frontal
# formula's lateral end position (policies.lateral_placement), −3 to +3 cm (`Config.frontal_actions`),
# chosen once per stride from (ẏ⁺, hip − stance ankle along y), both toward the swing side; eq. 3's delayed
# reward over the frontal plane's own bounds (body roll, lateral speed:
# controller3d.FRONTAL_BOUNDS), farsighted as S1–S2. Each plane's learner is punished by its
# own plane's failures only (with the frontal formula, the sagittal learner by both planes': the
# formula cannot learn, the sagittal learner can avoid the states where it fails). The
# alternatives tried (absolute placements, wider corrections, credit to both, exploration, a myopic
# capture-point reward) learned less: results/explorations/frontal_3d_exploration.json. Wider
# corrections let a learner widen its steps by 4-8 cm, where the walk fails by V_u, a sagittal
# failure the frontal learner is not punished for: ±6 cm reached 100 s in 10 of 16 tuning
# learners, ±4 cm in 12, ±3 cm in 15.
FRONTAL = Implementation("lateral", _grid(-0.03, 0.03, 0.01), rollout.S1_BOUNDS, -1.0, 0.9, False)
FRONTAL_MODES = ("formula", "learned")  # the frontal placement: the controller's LIP formula, or a learner


@dataclasses.dataclass(frozen=True)
class CmacLayout:
  """Tile coding of the stride state (ẋ⁺, x_ha⁺, l_step⁺) and the action; a commanded
  implementation tiles ẋ_d too, over the drawn range, with a fourth width."""

  low: tuple[float, float, float] = (-0.1, -0.1, 0.0)
  high: tuple[float, float, float] = (1.3, 0.3, 0.5)
  width: tuple[float, ...] = (0.5, 0.1, 1.0)  # l_step⁺ effectively unused: one tile
  action_tile: int | tuple[int, ...] = 14  # actions per tile along the action (of 21 for S1); a tuple cycles over tilings
  n_tilings: int = 16


# The frontal learner's tile coding of (ẏ⁺, lateral offset) and its 7 corrections (1 cm
# apart): ẏ⁺ tiles 0.2 m/s over ±0.8 (the failure bound), offsets 0.05 m over −0.1–0.3 m, 3
# corrections per action tile.
FRONTAL_CMAC = CmacLayout(low=(-0.8, -0.1), high=(0.8, 0.3), width=(0.2, 0.05), action_tile=3, n_tilings=16)


@dataclasses.dataclass(frozen=True)
class Config:
  """Static learning configuration: shapes and counts (part of the compiled program)."""

  implementation: str = "s1"
  cmac: CmacLayout = CmacLayout()
  max_trials: int = 100
  target_s: float = 100.0  # the learning target: this many seconds of walking in one trial
  alpha: float = 1.0
  epsilon: float = 0.0
  # How the seed draws the tiling offsets (agent.OFFSETS). Lattice: at T_s 0.5 the median fell
  # from 64 to 54 trials over 256 seeds (results/explorations/s1_swing_cmac_exploration.json).
  offsets: str = "lattice"
  stride_log: int = 1024  # strides logged per learner (trial, time, action, ẋ⁺) for Fig. 6 ...
  stride_log_window: float = 20.0  # ... from the first seconds of each trial only
  timestep: float = 0.002  # s, the physics step (every model of the run is compiled with it)
  # When a learner is done (TARGETS): "paper", at its first trial walking target_s (§VI's count);
  # "frozen", once a snapshot of its greedy policy walks target_s with learning off, since the
  # updates within a walking trial change the policy (`Probe`).
  target: str = "paper"
  # Target "frozen": initial-speed offsets (m/s) of further evaluation starts, each the standing
  # start at the task's initial speed plus the offset; a snapshot must walk target_s from the
  # nominal one and all of these. A policy that walks from nearby starts also walks off the one
  # float32 trajectory it was learned on (results/frozen_replay).
  frozen_starts: tuple[float, ...] = ()
  # Target "frozen": a learner whose last `patience` learning trials all walked target_s while
  # no snapshot passed stops learning (stalled: it learns only from failures); 0: never.
  patience: int = 3
  command: speed.Drawn = speed.Drawn()  # the training schedule of a commanded implementation
  # On a 3D robot (FRONTAL_MODES): the frontal plane's placement by the controller's LIP formula,
  # or learned by a second CMAC Q-learner (FRONTAL) beside the sagittal one.
  frontal: str = "formula"
  frontal_cmac: CmacLayout = FRONTAL_CMAC
  frontal_actions: tuple[float, ...] = FRONTAL.actions  # its corrections (m, outward)
  # Q of every untried (state, action), in [R_f, 0]. 0 (the paper's) is optimistic: an untried
  # action looks better than any tried one, so a greedy learner tries every action tile in each
  # new region of its inputs, failing often where the command keeps moving it to new regions.
  initial_q: float = 0.0

  @staticmethod
  def from_dict(d: dict) -> "Config":
    """The inverse of `dataclasses.asdict` (e.g. of a saved config)."""
    layout = CmacLayout(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["cmac"].items()})
    # Saved before these were options (results/paper's checkpoints lack the target and the
    # schedule, tests/fixtures/s1_b20_run all four): the scene's 0.002 s, the paper's target,
    # the default schedule, and `random_offsets` (always true) for offsets "random".
    d = {"timestep": 0.002, "target": "paper", **d}
    d["command"] = speed.Drawn(**d.get("command", {}))
    d["frozen_starts"] = tuple(d.get("frozen_starts", ()))
    if d.pop("random_offsets", False):
      d["offsets"] = "random"
    if "frontal_cmac" in d:  # saved before the corrections were an option: −6 to +6 cm
      d["frontal_actions"] = tuple(d.get("frontal_actions", _grid(-0.06, 0.06, 0.01)))
      d["frontal_cmac"] = CmacLayout(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["frontal_cmac"].items()})
    return Config(**{**d, "cmac": layout})

  def record(self) -> dict:
    """The fields as a dict, the frontal learner's left out where the formula places the foot
    and the frozen target's patience under the paper's (so the fingerprints of runs made before
they existed still match)."""
    d = dataclasses.asdict(self)
    if self.frontal == "formula":
      del d["frontal"], d["frontal_cmac"], d["frontal_actions"]
    if self.target == "paper":
      del d["patience"]
    return d

  def frontal_spec(self) -> cmac.Spec:
    c = self.frontal_cmac
    return cmac.make_spec(c.low, c.high, c.width, len(self.frontal_actions), c.action_tile, c.n_tilings)

  @property
  def impl(self) -> Implementation:
    return IMPLEMENTATIONS[self.implementation]

  def spec(self) -> cmac.Spec:
    c = self.cmac
    low, high = c.low, c.high
    if self.impl.commanded:
      low, high = low + (self.command.low,), high + (self.command.high,)
      if len(c.width) != len(low):
        raise ValueError(f"cmac: {self.implementation} tiles ẋ_d too: give {len(low)} tile widths, got {len(c.width)}")
    return cmac.make_spec(low, high, c.width, len(self.impl.actions), c.action_tile, c.n_tilings)

  def validate(self):
    if self.implementation not in IMPLEMENTATIONS:
      raise ValueError(f"implementation: unknown {self.implementation!r}; known: {', '.join(IMPLEMENTATIONS)}")
    if self.max_trials < 1:
      raise ValueError(f"max_trials must be at least 1, got {self.max_trials}")
    if not self.target_s > 0:
      raise ValueError(f"target_s must be positive, got {self.target_s}")
    if not self.alpha > 0:
      raise ValueError(f"alpha (step size) must be positive, got {self.alpha}")
    if not 0 <= self.epsilon <= 1:
      raise ValueError(f"epsilon must lie in [0, 1], got {self.epsilon}")
    if self.target not in TARGETS:
      raise ValueError(f"target: unknown {self.target!r}; known: {', '.join(TARGETS)}")
    if self.frozen_starts and self.target != "frozen":
      raise ValueError("frozen_starts: further evaluation starts need the target 'frozen'")
    if not all(np.isfinite(v) and 0 < abs(v) <= 0.2 for v in self.frozen_starts):
      raise ValueError(f"frozen_starts: initial-speed offsets must be non-zero, within ±0.2 m/s, got {self.frozen_starts}")
    if self.patience < 0:
      raise ValueError(f"patience must be >= 0 (0: never stop a stalled learner), got {self.patience}")
    if not (np.isfinite(self.initial_q) and self.impl.r_fail <= self.initial_q <= 0):
      raise ValueError(f"initial_q must lie in [R_f, 0] = [{self.impl.r_fail}, 0], got {self.initial_q}")
    if self.frontal not in FRONTAL_MODES:
      raise ValueError(f"frontal: unknown {self.frontal!r}; known: {', '.join(FRONTAL_MODES)}")
    if self.frontal == "learned":
      if self.impl.commanded:
        raise ValueError(f"frontal: a learned frontal placement is not built for {self.implementation}")
      fa = self.frontal_actions
      if not fa or any(b <= a for a, b in zip(fa, fa[1:])) or not all(np.isfinite(fa)):
        raise ValueError(f"frontal_actions: the corrections must be finite, non-empty and strictly increasing, got {fa}")
      self.frontal_spec()
    if self.offsets not in agent.OFFSETS:
      raise ValueError(f"offsets: unknown {self.offsets!r}; known: {', '.join(agent.OFFSETS)}")
    impl = self.impl
    if not impl.actions or any(b <= a for a, b in zip(impl.actions, impl.actions[1:])):
      raise ValueError("actions: the action set must be non-empty and strictly increasing")
    if not 0 <= impl.gamma < 1:
      raise ValueError(f"gamma must lie in [0, 1), got {impl.gamma}")
    if impl.myopic and impl.gamma != 0:
      raise ValueError(f"a myopic implementation (eq. 7) has gamma 0, got {impl.gamma}")
    robots.check_timestep(self.timestep)
    if impl.commanded:
      self.command.validate(impl.bounds)
    if self.stride_log < 0:
      raise ValueError(f"stride_log must be >= 0, got {self.stride_log}")
    self.spec()
    return self


class Pending(NamedTuple):
  """An action awaiting its reward."""

  x: jax.Array  # (inputs,) the stride state it was taken at (ẋ_d last, if commanded)
  a: jax.Array  # its index
  on: jax.Array  # bool: set (and not yet rewarded)


class Probe(NamedTuple):
  """Target "frozen": a snapshot of the policy walking from every evaluation start at once,
  greedy and learning off, beside the learning trials. A round passes when every walk reaches
  target_s and fails at its first fall; the next round takes a new snapshot at once."""

  sims: rollout.Sim  # (starts,) one walk per evaluation start, the nominal one first
  policy: Any  # the snapshot (`policy_state`'s structure)
  on: jax.Array  # bool: a round under way
  trial: jax.Array  # the learning trial in progress when the snapshot was taken
  rounds: jax.Array  # rounds begun
  command: speed.Command | None = None  # (starts,) a commanded implementation's ẋ_d per walk


class Learner(NamedTuple):
  sim: rollout.Sim  # the current trial
  agent: agent.AgentState
  key: jax.Array
  pending: Pending  # the action of the current stride
  waiting: Pending  # myopic only: the previous stride's action, until its ẋ′ is known
  trial: jax.Array  # number of the current trial, from 1
  done: jax.Array  # bool: target reached or trial limit used up
  trials_to_target: jax.Array  # the first trial that reached the target; 0 if none
  trials_to_frozen: jax.Array  # target "frozen": the trial whose snapshot walked; 0 if none
  curve: jax.Array  # (max_trials,) seconds walked per trial; NaN for trials not run
  causes: jax.Array  # (max_trials,) why each trial ended (rollout.CAUSES' bits; 0: it walked the target)
  last: rollout.Metrics  # metrics of the last finished trial
  log: jax.Array  # (stride_log, 4): trial, time in trial, action value, ẋ⁺; NaN where unused
  log_n: jax.Array
  steps: jax.Array  # physics steps run until done
  paper_steps: jax.Array  # ... of them until the first trial that reached the target ended (the paper's cost)
  idle: jax.Array  # target "frozen": learning over (trial limit, or stalled) while a round ends
  stalled: jax.Array  # target "frozen": stopped by `Config.patience`
  walks: jax.Array  # target "frozen": learning trials in a row that walked target_s
  start: jax.Array  # target "frozen": the evaluation start learning trials begin from
  probe: Probe | None = None  # target "frozen"
  command: speed.Command | None = None  # a commanded implementation's ẋ_d
  frontal: agent.AgentState | None = None  # the frontal learner (Config.frontal "learned")
  frontal_pending: Pending | None = None  # its action of the current stride


def stride_state(obs: ctl.StrideObs, desired_speed=None) -> jax.Array:
  """The CMAC input: (ẋ⁺, x_ha⁺, l_step⁺), and the stride's ẋ_d when it is commanded."""
  return jnp.stack([obs.speed, obs.x_ha, obs.step] + ([] if desired_speed is None else [desired_speed]))


def frontal_state(obs) -> jax.Array:
  """The frontal learner's input: (ẏ⁺, hip centre − stance ankle along y), toward the swing side."""
  return jnp.stack([obs.lateral_speed, obs.lateral_offset])


def policy_state(cfg: Config, ln: "Learner"):
  """What a learner's greedy policy reads (`replay.greedy`): its CMAC, and the frontal one's."""
  return (ln.agent, ln.frontal) if cfg.frontal == "learned" else ln.agent


def _where(c, a: Pending, b: Pending) -> Pending:
  return jax.tree.map(lambda u, v: jnp.where(c, u, v), a, b)


def credit(impl: Implementation, hp: agent.Hyper, ev: ctl.Events, fell, q_new, new: Pending,
           pending: Pending, waiting: Pending, desired_speed):
  """Which actions this physics step rewards, and the pending actions after it.

  Delayed reward (eq. 3): a stride start rewards the pending action with 0 + γ max Q(x′, ·).
  Myopic reward (eq. 7): ẋ′ must show the action's effect ("after each swing leg control has
  been executed", paper §VI.C), so an action is rewarded when the COM passes the ankle of the
  foot it placed, in the next stride (the current stride's ẋ′ is over the ankle the previous
  action placed); if the COM never passes it, with that stride's last hip speed. On failure
  every action still pending gets R_f. `new` is the action taken if a stride starts now. A
  commanded implementation measures each action against the ẋ_d of its own stride (its state's
  last input), not the one in force when ẋ′ is measured.

  Returns ([(action, TD target, apply)], pending, waiting).
  """
  start = ev.stride_start
  fail = jnp.float32(hp.r_fail)
  if not impl.myopic:
    rewarded = (pending, agent.target(hp, jnp.float32(0.0), q_new, False), start & pending.on)
    pending = _where(start, new, pending)
    updates = [rewarded, (pending, fail, fell & pending.on)]
    return updates, pending._replace(on=pending.on & ~fell), waiting
  def r(p, v):
    return jnp.where(fell, fail, -impl.k_r * jnp.abs(v - (p.x[-1] if impl.commanded else desired_speed)))
  never_passed = (waiting, r(waiting, ev.vpcom_speed), start & waiting.on)
  waiting, pending = _where(start, pending, waiting), _where(start, new, pending)
  measured = ev.crossed | fell
  updates = [never_passed, (waiting, r(waiting, ev.obs.speed), measured & waiting.on),
             (pending, fail, fell & pending.on)]
  return updates, pending._replace(on=pending.on & ~fell), waiting._replace(on=waiting.on & ~measured)


def greedy(cfg: Config, dtype=jnp.float32):
  """policy(policy state, stride obs[, ẋ_d]) → action value of `dtype`, greedy (ε = 0, ties to
  the first); ẋ_d is an input only where the implementation is commanded."""
  spec = cfg.spec()
  def policy(state, obs, v=None):
    # The action table is made where the policy is traced (float64 only exists under x64 mode).
    if cfg.frontal == "learned":  # (sagittal, frontal) learners: both placements
      state, frontal = state
    x = stride_state(obs, v if cfg.impl.commanded else None)
    value = jnp.asarray(cfg.impl.actions, dtype)[jnp.argmax(agent.q(spec, state, x))]
    if cfg.frontal == "learned":
      lateral = agent.q(cfg.frontal_spec(), frontal, frontal_state(obs))
      return value, jnp.asarray(cfg.frontal_actions, dtype)[jnp.argmax(lateral)]
    return value
  return policy


def make(cfg: Config):
  """(init, step) for one learner; `vmap` them with `batch_fns`."""
  cfg.validate()
  spec, impl = cfg.spec(), cfg.impl
  actions = jnp.asarray(impl.actions, jnp.float32)
  hp = agent.Hyper(alpha=cfg.alpha, gamma=impl.gamma, epsilon=cfg.epsilon, r_fail=impl.r_fail)
  frozen = cfg.target == "frozen"
  policy = greedy(cfg)

  lateral = cfg.frontal == "learned"
  if lateral:
    fspec = cfg.frontal_spec()
    factions = jnp.asarray(cfg.frontal_actions, jnp.float32)
    fhp = agent.Hyper(alpha=cfg.alpha, gamma=FRONTAL.gamma, epsilon=0.0, r_fail=FRONTAL.r_fail)

  def observe(env, sim, command, trial, evaluation=0):
    """This step's controller events, a stride starting now's ẋ_d (and the env under it), and
    its CMAC input."""
    d = sim.data
    with jax.named_scope("controller"):
      ev = rollout.controller_for(env.model).events(env.geom, env.gains, env.task, sim.gait, *rollout.sensed(env, d),
                                                    rollout.ground(env))
    if impl.commanded:
      command = speed.advance(command, ev.stride_start, d.time, trial, evaluation)
      env = env._replace(task=speed.task_at(env.task, command.speed, cfg.command.scale_step))
    return ev, env, command, stride_state(ev.obs, None if command is None else command.speed)

  def init(env: rollout.Env, key) -> Learner:
    k_agent, key = jax.random.split(key)
    command = None
    if impl.commanded:
      k_cmd, key = jax.random.split(key)
      command = speed.command(speed.drawn(cfg.command), k_cmd)
    sim = rollout.init(env)
    nan, zero, no = jnp.float32(jnp.nan), jnp.int32(0), jnp.bool_(False)
    none = Pending(jnp.zeros(len(spec.low), jnp.float32), zero, no)
    frontal = frontal_pending = None
    if lateral:  # its tilings from the seed too, apart from the sagittal learner's
      frontal = agent.init(fspec, jax.random.fold_in(k_agent, 1), cfg.alpha, cfg.offsets)
      frontal_pending = Pending(jnp.zeros(2, jnp.float32), zero, no)
    ag = agent.init(spec, k_agent, cfg.alpha, cfg.offsets, cfg.initial_q)
    probe = None
    if frozen:  # each walk restarts at its own start (its qpos0, qvel0)
      qpos, qvel = evaluation_starts(cfg, env)
      n = qpos.shape[0]
      probe = Probe(sims=jax.vmap(lambda q, v: rollout.start(env.model, q, v))(qpos, qvel),
                    policy=(ag, frontal) if lateral else ag, on=no, trial=zero, rounds=zero,
                    command=None if command is None else jax.tree.map(lambda x: jnp.stack([x] * n), command))
    return Learner(sim=sim, agent=ag, key=key, pending=none, waiting=none, trial=jnp.int32(1), done=no,
                   trials_to_target=zero, trials_to_frozen=zero,
                   curve=jnp.full((cfg.max_trials,), nan), causes=jnp.zeros(cfg.max_trials, jnp.int32),
                   last=sim.metrics,
                   log=jnp.full((cfg.stride_log, 4), nan), log_n=zero, steps=zero, paper_steps=zero,
                   idle=no, stalled=no, walks=zero, start=zero, probe=probe, command=command,
                   frontal=frontal, frontal_pending=frontal_pending)

  def probe_step(env: rollout.Env, pr: Probe):
    """Every evaluation walk one physics step under the snapshot: (walks, commands, fell (starts,))."""
    def one(sim, command, k):
      ev, env_k, command, x = observe(env, sim, command, pr.trial, k + 1)
      choice = policy(pr.policy, ev.obs, None if command is None else command.speed)
      sim, _, fell = rollout.sim_step(impl.action, lambda *_: choice, env_k, None, sim, restart_diverged=False)
      return sim, command, fell
    return jax.vmap(one)(pr.sims, pr.command, jnp.arange(1 + len(cfg.frozen_starts)))

  def step(env: rollout.Env, ln: Learner, starts=None) -> Learner:
    """One physics step; `starts`: `evaluation_starts(cfg, env)` (with frozen_starts only)."""
    dt = env.model.opt.timestep
    target_steps = jnp.round(cfg.target_s / dt).astype(jnp.int32)
    # Q(x′, ·) once per physics step serves the policy and the TD target alike; reading the
    # weights once also lets XLA update them in place instead of copying the table.
    ev_now, env, command, x_new = observe(env, ln.sim, ln.command, ln.trial)
    with jax.named_scope("learner"):
      q_new = agent.q(spec, ln.agent, x_new)
      greedy_a = jnp.argmax(q_new).astype(jnp.int32)  # ties to the first action
      if cfg.epsilon > 0:  # static: a greedy learner draws no random numbers
        key, k_act = jax.random.split(ln.key)
        a_new = agent.act(q_new, hp.epsilon, k_act)
      else:
        key, a_new = ln.key, greedy_a
    if lateral:  # the frontal learner's choice, greedy, at the same stride start
      x_f = frontal_state(ev_now.obs)
      with jax.named_scope("learner"):
        q_f = agent.q(fspec, ln.frontal, x_f)
        a_f = jnp.argmax(q_f).astype(jnp.int32)
      choice = (actions[a_new], factions[a_f])
    else:
      choice = actions[a_new]
    sim, ev, fell = rollout.sim_step(impl.action, lambda *_: choice, env, None, ln.sim,
                                     restart_diverged=False)  # failed trials restart below
    live = ~ln.done
    learning = live & ~ln.idle

    # Failure is checked at every physics step; a stride start makes the new action pending.
    # With a frontal learner each plane's learner is punished by its own plane's bounds; a
    # trial the other plane ended drops its pending action unrewarded.
    own = fell
    if lateral:
      own, own_f = controller3d.failed_planes(env.bounds, sim.data.qpos, sim.data.qvel)
    with jax.named_scope("learner"):
      updates, pending, waiting = credit(impl, hp, ev, own, q_new, Pending(x_new, a_new, jnp.bool_(True)),
                                         ln.pending, ln.waiting, env.task.desired_speed)
      if lateral:
        pending, waiting = pending._replace(on=pending.on & ~fell), waiting._replace(on=waiting.on & ~fell)
      ag = ln.agent
      for p, tgt, apply in updates:
        ag, _ = agent.learn(spec, ag, hp, p.x, p.a, tgt, learning & apply)
      frontal, frontal_pending = ln.frontal, ln.frontal_pending
      if lateral:
        f_updates, frontal_pending, _ = credit(FRONTAL, fhp, ev, own_f, q_f, Pending(x_f, a_f, jnp.bool_(True)),
                                              frontal_pending, frontal_pending, None)
        frontal_pending = frontal_pending._replace(on=frontal_pending.on & ~fell)
        for p, tgt, apply in f_updates:
          frontal, _ = agent.learn(fspec, frontal, fhp, p.x, p.a, tgt, learning & apply)

    walked = sim.metrics.walked
    reached = learning & ~fell & (walked >= target_steps)
    ttt = jnp.where(reached & (ln.trials_to_target == 0), ln.trial, ln.trials_to_target)
    cut = jnp.bool_(False)
    if frozen:  # the snapshot's walks, and the round's outcome
      pr = ln.probe
      psims, pcommand, pfell = probe_step(env, pr)
      failed = pr.on & jnp.any(pfell)
      passed = pr.on & ~failed & (psims.metrics.walked[0] >= target_steps)  # the walks began together
      first = jnp.argmax(pfell).astype(jnp.int32)  # the first start a walk fell from
      # Learning moves to where the snapshot fell, cutting (unrewarded) a trial from elsewhere.
      cut = learning & failed & (first != ln.start)
      start = jnp.where(learning & failed, first, ln.start)
      if impl.myopic:
        waiting = waiting._replace(on=waiting.on & ~cut)
      pending = pending._replace(on=pending.on & ~cut)
      if lateral:
        frontal_pending = frontal_pending._replace(on=frontal_pending.on & ~cut)
    ended = learning & (fell | reached | cut)
    walks = ln.walks
    if frozen:
      walks = jnp.where(ended & fell, 0, walks + reached)
    i = jnp.clip(ln.trial - 1, 0, cfg.max_trials - 1)
    curve = ln.curve.at[i].set(jnp.where(ended, walked * dt, ln.curve[i]))
    why = jnp.where(fell, sim.metrics.cause, jnp.where(cut, rollout.CUT, 0))
    causes = ln.causes.at[i].set(jnp.where(ended, why, ln.causes[i]))
    log, log_n = ln.log, ln.log_n
    if cfg.stride_log:
      logged = learning & ev.stride_start & (log_n < cfg.stride_log) & (ln.sim.data.time < cfg.stride_log_window)
      row = jnp.stack([ln.trial.astype(jnp.float32), ln.sim.data.time, actions[a_new], ev.obs.speed])
      j = jnp.minimum(log_n, cfg.stride_log - 1)
      log, log_n = log.at[j].set(jnp.where(logged, row, log[j])), log_n + logged
    out_of_trials = ended & (ln.trial >= cfg.max_trials)
    idle, stalled, probe, ttf = ln.idle, ln.stalled, ln.probe, ln.trials_to_frozen
    if not frozen:
      done = ln.done | reached | out_of_trials
    else:
      stall = ended & reached & (cfg.patience > 0) & (walks >= cfg.patience) & ~passed
      idle = ln.idle | out_of_trials | stall
      # stalled: stopped learning by patience, and no later pass of the round then under way
      stalled = (ln.stalled | (stall & ~out_of_trials & ~ln.idle)) & ~passed
      # A new round at once after a failed one, from the first trial that reached the target on.
      begin = live & ~idle & ~passed & (ttt > 0) & (~pr.on | failed)
      on = (pr.on & ~failed & ~passed) | begin
      done = ln.done | passed | (idle & ~on)
      snapshot = jax.tree.map(lambda a, b: jnp.where(begin, a, b), (ag, frontal) if lateral else ag, pr.policy)
      # A learner done by a passing snapshot keeps it: the policy that walked.
      if lateral:
        ag, frontal = (jax.tree.map(lambda a, b: jnp.where(passed, a, b), s, c) for s, c in zip(pr.policy, (ag, frontal)))
      else:
        ag = jax.tree.map(lambda a, b: jnp.where(passed, a, b), pr.policy, ag)
      ttf = jnp.where(passed, pr.trial, ln.trials_to_frozen)
      with jax.named_scope("restart"):
        again = pfell | begin
        psims = jax.vmap(lambda s, w: rollout.restart(env.model, s, w))(psims, again)
        if pcommand is not None:
          pcommand = speed.restart(pcommand, again)
      probe = Probe(sims=psims, policy=snapshot, on=on, trial=jnp.where(begin, ln.trial, pr.trial),
                    rounds=pr.rounds + begin, command=pcommand)
    last = jax.tree.map(lambda a, b: jnp.where(ended, a, b), sim.metrics, ln.last)
    # Every failure (a non-finite state included) restarts from the standing start; under the
    # frozen target so does every learning trial that ended, from the start learning is at; a
    # learner that is done walks on, frozen.
    with jax.named_scope("restart"):
      restarts = fell if not frozen else fell | ended
      at = None
      if cfg.frozen_starts:  # static: the start learning is at
        at = jax.tree.map(lambda a: a[start], starts)
      sim = rollout.restart(env.model, sim, restarts, at)
      if command is not None:
        command = speed.restart(command, restarts)
    return Learner(sim=sim, agent=ag, key=key, pending=pending, waiting=waiting,
                   trial=ln.trial + (ended & ~done & ~idle), done=done, trials_to_target=ttt, trials_to_frozen=ttf,
                   curve=curve, causes=causes, last=last, log=log, log_n=log_n, steps=ln.steps + live,
                   paper_steps=ln.paper_steps + (live & (ln.trials_to_target == 0)), idle=idle, stalled=stalled,
                   walks=walks, start=start if frozen else ln.start, probe=probe, command=command,
                   frontal=frontal, frontal_pending=frontal_pending)

  return init, step


def evaluation_starts(cfg: Config, env: rollout.Env):
  """(qpos, qvel) of the evaluation trials' standing starts, stacked in order (the nominal one
  first, then one per frozen_starts offset): constant over a run, so a chunk computes them once."""
  offsets = jnp.asarray((0.0, *cfg.frozen_starts), jnp.float32)
  start = rollout.controller_for(env.model).standing_start
  return jax.vmap(lambda off: start(
      env.geom, env.task._replace(initial_speed=env.task.initial_speed + off), env.gains))(offsets)


@functools.lru_cache(maxsize=8)  # one compile per (config, chunk) in a process
def batch_fns(cfg: Config, chunk_steps: int, donate: bool = True):
  """Jitted (init, advance) over a batch: init(env, keys) → learners; advance(env, learners)
  runs `chunk_steps` physics steps (donating the learners' buffers unless `donate` is False)."""
  init, step = make(cfg)

  def run_chunk(env, ln):
    starts = evaluation_starts(cfg, env) if cfg.frozen_starts else None
    return jax.lax.scan(lambda l, _: (step(env, l, starts), None), ln, None, length=chunk_steps)[0]

  def v_init(env, keys):
    return jax.vmap(init, in_axes=(rollout.env_axes(env), 0))(env, keys)

  def v_advance(env, ln):
    return jax.vmap(run_chunk, in_axes=(rollout.env_axes(env), 0))(env, ln)

  return jax.jit(v_init), jax.jit(v_advance, donate_argnums=1 if donate else ())
