"""Controller: the support-phase state machine on scripted contact sequences, the standing
start, and the swing trajectory."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import robots

DT = 0.01
ROBOT = "spring_flamingo"


def _task(**kw):
  base = dict(swing_time=0.3, step_length=0.3, desired_speed=0.7, initial_speed=0.4, ankle_control=1.0)
  base.update(kw)
  return ctl.Task(*(jnp.float32(base[f]) for f in ctl.Task._fields))


@pytest.fixture(scope="module")
def setup():
  g = robots.geometry(robots.get_robot(ROBOT))
  gains = jax.tree.map(jnp.float32, robots.ROBOTS[ROBOT].gains)
  task = _task()
  stand, _ = ctl.standing_start(g, task)
  lifted = {}
  for leg in (0, 1):  # that leg's knee bent further, its foot off the floor
    q = stand.at[4 + 3 * leg].add(0.4).at[3 + 3 * leg].add(-0.2)
    lifted[leg] = q
  policy = lambda obs: jnp.float32(0.1) + 0.0 * obs.speed
  step = jax.jit(lambda gs, q: ctl.step(ctl.FOOT_X, g, gains, task, gs, q, jnp.zeros(9), policy, DT))
  return g, gains, stand, lifted, step


def _script(setup, contacts):
  """Runs the controller through a scripted sequence of (left down?, right down?) contacts."""
  g, gains, stand, lifted, step = setup
  gs = ctl.init_gait()
  states, events = [], []
  for right_down, left_down in contacts:
    q = stand if (right_down and left_down) else lifted[1] if right_down else lifted[0]
    gs, tau, ev = step(gs, q)
    assert np.all(np.isfinite(tau))
    states.append(int(ctl.paper_state(gs)))
    events.append(jax.device_get(ev))
  return states, events


def test_lifted_configurations_set_contact(setup):
  g, _, stand, lifted, _ = setup
  r, l = kin.legs(g, stand)
  for leg in (r, l):
    assert min(leg.heel[1], leg.toe[1]) <= robots.CONTACT_RADIUS + ctl.CONTACT_TOL
  r, l = kin.legs(g, lifted[1])  # left lifted
  assert min(l.heel[1], l.toe[1]) > robots.CONTACT_RADIUS + 0.01
  assert min(r.heel[1], r.toe[1]) <= robots.CONTACT_RADIUS + ctl.CONTACT_TOL


def test_state_sequence_on_scripted_contacts(setup):
  """Right support → (swing foot lands after T_s) → right-to-left hand-over → left support → ..."""
  n_swing = 45  # 0.45 s of single support, longer than T_s = 0.3 s
  seq = [(True, False)] * 10 + [(True, True)] * (n_swing - 10)  # left foot down early: ignored before T_s
  seq += [(True, True)] * 5  # hand-over (0.03 s)
  seq += [(False, True)] * 40 + [(True, True)] * 10  # left support; right foot lands
  states, events = _script(setup, seq)
  # The first step begins a stride in right support (state 5).
  assert events[0].stride_start and states[0] == 5
  td = [i for i, e in enumerate(events) if e.touchdown]
  # Touch-down only once T_s has elapsed with the swing foot down: step 30 (t = 0.30 s; the
  # float32 phase clock may land one step later).
  assert td[0] in (30, 31), td
  assert states[td[0]] == 7  # right → left transition
  starts = [i for i, e in enumerate(events) if e.stride_start]
  assert starts[0] == 0
  # The hand-over lasts 0.03 s (3 steps, or 4 by float32 rounding), then left support (state 6).
  assert starts[1] - td[0] in (3, 4), (starts, td)
  assert all(s == 7 for s in states[td[0]:starts[1]])
  assert states[starts[1]] == 6
  # In left support the right foot is the swing foot: landing before T_s is ignored.
  assert 8 in states
  assert len(td) >= 2 and states[td[1]] == 8


def test_no_touchdown_without_contact(setup):
  """A swing foot that never reaches the floor keeps the biped in single support."""
  states, events = _script(setup, [(True, False)] * 80)
  assert set(states) == {5}
  assert not any(e.touchdown for e in events)
  assert sum(bool(e.stride_start) for e in events) == 1


def test_standing_start(setup):
  """Feet together under the hip, flat on the floor, hip at the desired height, both feet still."""
  g, _, _, _, _ = setup
  task = _task(initial_speed=0.4)
  q, qd = ctl.standing_start(g, task)
  np.testing.assert_allclose(q[1], g.hip_height, atol=1e-6)
  (r, l), (rd, ld) = jax.jvp(lambda x: kin.legs(g, x), (q,), (qd,))
  for leg, leg_d in ((r, rd), (l, ld)):
    np.testing.assert_allclose(leg.ankle[0], q[0], atol=1e-5)
    np.testing.assert_allclose([leg.heel[1], leg.toe[1]], robots.CONTACT_RADIUS, atol=1e-5)
    np.testing.assert_allclose(leg.foot_angle, 0.0, atol=1e-6)
    np.testing.assert_allclose(np.r_[leg_d.heel, leg_d.toe], 0.0, atol=1e-5)
  np.testing.assert_allclose(qd[0], 0.4, atol=1e-6)
  assert 0 < q[4] < robots.KNEE_RANGE[1]  # knee flexed forward, inside its range


def test_cubic_endpoints():
  p, v = ctl._cubic(0.1, -0.5, 0.3, 0.3, jnp.float32(0.0))
  np.testing.assert_allclose([p, v], [0.1, -0.5], atol=1e-6)
  p, v = ctl._cubic(0.1, -0.5, 0.3, 0.3, jnp.float32(0.3))
  np.testing.assert_allclose([p, v], [0.3, 0.0], atol=1e-6)
  p, v = ctl._cubic(0.1, -0.5, 0.3, 0.3, jnp.float32(0.5))
  np.testing.assert_allclose([p, v], [0.3, 0.0], atol=1e-6)
  # velocity is the derivative of position
  t = jnp.float32(0.13)
  dp = jax.grad(lambda s: ctl._cubic(0.1, -0.5, 0.3, 0.3, s)[0])(t)
  np.testing.assert_allclose(dp, ctl._cubic(0.1, -0.5, 0.3, 0.3, t)[1], rtol=1e-4)


def test_ankle_torque_bounds_and_limp(setup):
  """Stance ankle torque follows eq. 4, clipped by eq. 5–6, on top of the stance leg's gravity
  compensation (the foot-flat PD is zero on a flat, still foot); a limp ankle drops eq. 4."""
  g, gains, stand, _, _ = setup
  gs = ctl.init_gait()._replace(fresh=jnp.bool_(False), t=jnp.float32(0.1), swing_time=jnp.float32(0.3))
  qd = jnp.zeros(9)
  policy = lambda obs: jnp.float32(0.1)
  mg = float(g.total_mass) * kin.G
  grav = float(kin.stance_gravity(g, jnp.float32(0.0), stand[3:6])[2])
  linear = 0.25 * mg * float(g.toe) / float(gains.b_ankle)  # a speed error inside the clip
  for speed, expect in ((0.7 + linear, float(gains.b_ankle) * linear), (5.0, 0.5 * mg * float(g.toe)),
                        (-5.0, -0.5 * mg * float(g.heel))):
    _, tau, _ = ctl.step(ctl.FOOT_X, g, gains, _task(), gs, stand, qd.at[0].set(speed), policy, DT)
    _, tau_off, _ = ctl.step(ctl.FOOT_X, g, gains, _task(ankle_control=0.0), gs, stand, qd.at[0].set(speed), policy, DT)
    np.testing.assert_allclose(tau[2], expect + grav, rtol=1e-3)
    np.testing.assert_allclose(tau_off[2], grav, atol=1e-3)


def test_failure_cause_names_each_bound_it_crosses():
  """controller.cause sets one bit per bound of eq. 3 the state is past (several at once), and
  controller3d.cause adds the frontal plane's; rollout.cause_name spells them."""
  from mjxbiped import controller3d, rollout
  b = rollout.Bounds(*map(jnp.float32, rollout.S1_BOUNDS))
  q, v = jnp.asarray([0.0, 0.8, 0.0]), jnp.asarray([0.7, 0.0, 0.0])
  name = lambda q, v: rollout.cause_name(ctl.cause(b, q, v))
  assert name(q, v) == "none" and not ctl.failed(b, q, v)
  assert name(q, v.at[0].set(-0.2)) == "V_l"
  assert name(q, v.at[0].set(1.4)) == "V_u"
  assert name(q.at[1].set(0.4), v.at[0].set(1.4)) == "V_u+Z_l" and ctl.failed(b, q.at[1].set(0.4), v)
  assert name(q.at[2].set(jnp.nan), v) == "non-finite"
  b3 = controller3d.Bounds3D(*b, roll=jnp.float32(0.5), lateral_speed=jnp.float32(0.8))
  q3 = jnp.zeros(7).at[2].set(0.8).at[3].set(1.0)  # level, upright
  v3 = jnp.zeros(6).at[0].set(0.7)
  assert rollout.cause_name(controller3d.cause(b3, q3, v3)) == "none"
  tilted = q3.at[3:7].set(jnp.asarray([jnp.cos(0.3), jnp.sin(0.3), 0.0, 0.0]))  # roll 0.6 rad
  assert rollout.cause_name(controller3d.cause(b3, tilted, v3.at[1].set(-0.9))) == "roll+lateral speed"
  sag, front = controller3d.failed_planes(b3, q3, v3.at[0].set(1.4))
  assert bool(sag) and not bool(front)
