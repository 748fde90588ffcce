"""MJX (float32) against C MuJoCo (float64) on Spring Flamingo walking off its standing start.

The torque sequence is recorded once from C MuJoCo running the walking controller closed loop
(task: T_s 0.3 s, step 0.3 m, ẋ_d 0.7 m/s, start 0.4 m/s, ankle control on with the robot's
own gains, B_a 640 N s; LIP foot placement)
for 200 steps of 2 ms: double support, lift-off of the left foot (~step 22), right single
support, left touch-down (~step 180). Both simulators then get exactly these torques:

* one step from each recorded C state ("teacher forced": local error of mjx.step alone), and
* the whole sequence open loop from the standing start (the error that accumulates).

Two sets of solver options: the model's own, i.e. the fast options of assets/scene.xml (Newton,
1 iteration, 4 line-search iterations, Euler, eulerdamp off), and converged ones (MuJoCo's
defaults of 100 iterations / 50 line-search iterations, eulerdamp on).
"""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from numpy.testing import assert_allclose

from mjxbiped import controller as ctl
from mjxbiped import policies, reference, robots

ROBOT = "spring_flamingo"
N = 200
LIFTOFF_BY = 40  # the left foot is off the floor from this step ...
TOUCHDOWN_AFTER = 160  # ... to at least this one
FAST_WINDOW = 150  # open-loop comparison window of the fast options: single support, no impact


def _task():
  return ctl.Task(*(jnp.float32(v) for v in (0.3, 0.3, 0.7, 0.4, 1.0)))

@pytest.fixture(scope="module")
def setup():
  p = robots.get_robot(ROBOT)
  g = robots.geometry(p)
  task = _task()
  qpos0, qvel0 = ctl.standing_start(g, task)
  return p, g, task, np.asarray(qpos0), np.asarray(qvel0)


def _c_states(m, qpos0, qvel0, torques=None, controller=None):
  """C MuJoCo for N steps from (qpos0, qvel0) under recorded `torques` or a closed-loop
  `controller` (qpos, qvel) → torques. Returns arrays over steps 0..N of qpos, qvel,
  qacc_warmstart, the torques applied at each step and the contact geoms' floor contacts."""
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:] = qpos0, qvel0
  geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in robots.CONTACT_GEOMS]
  qpos, qvel, warm, ctrl, contact = [], [], [], [], []
  for k in range(N + 1):
    qpos.append(d.qpos.copy()), qvel.append(d.qvel.copy()), warm.append(d.qacc_warmstart.copy())
    if k == N:
      break
    d.ctrl[:] = torques[k] if torques is not None else controller(d.qpos, d.qvel)
    ctrl.append(d.ctrl.copy())
    mujoco.mj_step(m, d)
    touching = set(d.contact.geom[:d.ncon].ravel())
    contact.append([gid in touching for gid in geoms])
  return dict(qpos=np.array(qpos), qvel=np.array(qvel), warm=np.array(warm), ctrl=np.array(ctrl),
              contact=np.array(contact))


@pytest.fixture(scope="module")
def recorded(setup):
  """The walking controller closed loop in C MuJoCo (model options): the torque sequence."""
  p, g, task, qpos0, qvel0 = setup
  gains = jax.tree.map(jnp.float32, p.gains)  # the robot's own, B_a included
  pp = policies.lip_params(g, gains, task, jnp.asarray(p.lip, jnp.float32))
  m = robots.build_model(p)
  step = jax.jit(functools.partial(ctl.step, ctl.FOOT_X, policy=lambda o: policies.lip_foot_placement(pp, o),
                                   dt=float(m.opt.timestep)))
  state = [ctl.init_gait()]

  def controller(qpos, qvel):
    state[0], tau, _ = step(g, gains, task, state[0], jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32))
    return np.asarray(tau, np.float64)
  return _c_states(m, qpos0, qvel0, controller=controller)


def _rollout(mx):
  """jit: N mjx.steps under the recorded torques, each step starting either from the previous
  MJX state (forced = False: open loop) or from the recorded C state (forced = True)."""
  def run(d, xs, forced):
    def f(d, x):
      u, q, v, w = x
      pick = lambda c, own: jnp.where(forced, c, own)
      d = d.replace(qpos=pick(q, d.qpos), qvel=pick(v, d.qvel), qacc_warmstart=pick(w, d.qacc_warmstart), ctrl=u)
      d = mjx.step(mx, d)
      return d, (d.qpos, d.qvel)
    return jax.lax.scan(f, d, xs)[1]
  return jax.jit(run)


def _mjx_runs(m, c, qpos0, qvel0):
  """(open-loop, teacher-forced) MJX (qpos, qvel) after each of the N steps, as numpy."""
  mx = mjx.put_model(m)
  d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos0, jnp.float32), qvel=jnp.asarray(qvel0, jnp.float32))
  f32 = lambda a: jnp.asarray(a, jnp.float32)
  xs = (f32(c["ctrl"]), f32(c["qpos"][:-1]), f32(c["qvel"][:-1]), f32(c["warm"][:-1]))
  run = _rollout(mx)
  return [tuple(np.asarray(a, np.float64) for a in run(d0, xs, jnp.bool_(forced))) for forced in (False, True)]


@pytest.fixture(scope="module")
def fast(setup, recorded):
  """Model options (scene.xml fast settings): C reference = the recorded run itself."""
  p, _, _, qpos0, qvel0 = setup
  m = robots.build_model(p)
  open_loop, forced = _mjx_runs(m, recorded, qpos0, qvel0)
  return recorded, open_loop, forced


@pytest.fixture(scope="module")
def converged(setup, recorded):
  """Converged solver options: C replays the recorded torques open loop, and so does MJX."""
  p, _, _, qpos0, qvel0 = setup
  m = reference.default_solver(robots.build_model(p))
  c = _c_states(m, qpos0, qvel0, torques=recorded["ctrl"])
  open_loop, forced = _mjx_runs(m, c, qpos0, qvel0)
  return c, open_loop, forced, m


def test_model_options_are_the_scene_fast_options():
  """The compiled robot keeps scene.xml's options, and put_model carries them into MJX."""
  scene = mujoco.MjModel.from_xml_path(str(robots.SCENE)).opt
  m = robots.build_model(robots.get_robot(ROBOT))
  for field in ("timestep", "iterations", "ls_iterations", "integrator", "solver", "cone",
                "disableflags", "tolerance", "ls_tolerance", "impratio"):
    assert getattr(m.opt, field) == getattr(scene, field), field
  assert (m.opt.timestep, m.opt.iterations, m.opt.ls_iterations) == (0.002, 1, 4)
  assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
  assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
  assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
  mx = mjx.put_model(m)
  assert (mx.opt.iterations, mx.opt.ls_iterations) == (1, 4)
  assert float(mx.opt.timestep) == pytest.approx(0.002)


def test_reference_run_is_the_intended_regime(recorded):
  """Premise of the comparisons: the right foot stays on the floor for all 200 steps, the left
  one lifts off and lands again after step 160, and the hip stays near 0.74 m."""
  contact = recorded["contact"]  # (N, [r_heel, r_toe, l_heel, l_toe])
  assert contact[1:, :2].all()  # (at step 0 the spheres touch at distance 0: no contact yet)
  assert contact[1, 2:].any()
  assert not contact[LIFTOFF_BY:TOUCHDOWN_AFTER, 2:].any()
  assert contact[TOUCHDOWN_AFTER:, 2:].any()
  assert np.abs(recorded["qpos"][:, 1] - 0.74).max() < 0.02
  assert np.all(np.abs(recorded["ctrl"]) < 60)


def test_mjx_step_matches_c_fast_options(fast):
  """One mjx.step from each recorded C state (qpos, qvel, qacc_warmstart, ctrl), fast options.

  Where the one-iteration Newton solve is converged (the great majority of steps) MJX and C
  differ by float32 rounding: measured median qvel error 2e-6, qpos 6e-8. At a few steps it is
  not converged — the first steps from a cold warm start and the touch-down (~step 180), where
  even C's own answer is off its converged one by up to 0.8 m/s — and the two implementations'
  4-iteration line searches stop at different points: up to 5e-3 (start) and 0.4 m/s (impact)
  in one step. Asserted: ≥ 90 % of steps within qvel 5e-5 / qpos 1e-6; every single-support step
  before touch-down (40–160) within qvel 1e-4 / qpos 1e-6."""
  c, _, (q, v) = fast
  eq = np.abs(q - c["qpos"][1:]).max(1)
  ev = np.abs(v - c["qvel"][1:]).max(1)
  assert np.mean((ev < 5e-5) & (eq < 1e-6)) >= 0.9, (np.sort(ev)[-20:], np.sort(eq)[-20:])
  window = slice(LIFTOFF_BY, TOUCHDOWN_AFTER)
  assert_allclose(q[window], c["qpos"][1:][window], rtol=0, atol=1e-6)
  assert_allclose(v[window], c["qvel"][1:][window], rtol=0, atol=1e-4)


def test_mjx_rollout_matches_c_fast_options(fast):
  """Open loop under the recorded torques, fast options, steps 1–150 (no touch-down).

  The per-step differences of the cold start (above) are amplified by the open-loop dynamics
  (an unstabilised inverted pendulum on the stance foot): measured qpos error 1.3e-4 at step 50,
  5.8e-4 at 100, 2.5e-3 at 150; qvel 2.3e-3, 8.2e-3, 3.6e-2, with a 1e-2 transient of the light
  foot's ankle rate at step 5. Asserted: first 50 steps qpos atol 1e-3 (m, rad), qvel 3e-2; up to
  step 150 qpos 1e-2, qvel 0.1 (the hip moves ~0.15 m meanwhile)."""
  c, (q, v), _ = fast
  cq, cv = c["qpos"][1:], c["qvel"][1:]
  assert_allclose(q[:50], cq[:50], rtol=0, atol=1e-3)
  assert_allclose(v[:50], cv[:50], rtol=0, atol=3e-2)
  assert_allclose(q[:FAST_WINDOW], cq[:FAST_WINDOW], rtol=0, atol=1e-2)
  assert_allclose(v[:FAST_WINDOW], cv[:FAST_WINDOW], rtol=0, atol=0.1)
  assert cq[FAST_WINDOW - 1, 0] - cq[0, 0] > 0.1


def _mjx_step_f64(m, c, k):
  """(qpos, qvel) after one float64 mjx.step from C's state k."""
  with jax.enable_x64(True):
    mx = reference._wide(mjx.put_model(m))
    d = mjx.make_data(mx).replace(**{f: jnp.asarray(c[n][k], jnp.float64) for f, n in
                                     (("qpos", "qpos"), ("qvel", "qvel"), ("qacc_warmstart", "warm"), ("ctrl", "ctrl"))})
    d = jax.jit(mjx.step)(mx, d)
    return np.asarray(d.qpos), np.asarray(d.qvel)


def test_mjx_step_matches_c_converged_options(converged):
  """One mjx.step from each C state, converged options.

  Float32 rounding: measured median qvel 2.7e-6, and qvel ≤ 6e-5 / qpos ≤ 1.2e-7 at 198 of the
  200 steps, the touch-down included. At the other two the right foot's ankle spins (9.8 rad/s
  on its toe alone at step 180, 30 rad/s with the foot off the floor at step 198) and MJX's
  float32 solve is off by qvel 4.3e-3 / 7.6e-4, qpos 8.7e-6 / 1.5e-6 (at B_a 20 these steps
  are gentler: max qvel 1.5e-4, qpos 3e-7). MJX in float64 from the same states equals C there
  to 1.4e-13: float32 arithmetic, not a model difference. Asserted: ≥ 99 % of steps within
  the float32 bounds qvel 5e-4 / qpos 1e-6; every step within qvel 1e-2 / qpos 2e-5 (bounds
  chosen at 2.3× the measured worst); float64 MJX at the two worst steps within 1e-9 of C."""
  c, _, (q, v), m = converged
  eq = np.abs(q - c["qpos"][1:]).max(1)
  ev = np.abs(v - c["qvel"][1:]).max(1)
  assert np.mean((eq < 1e-6) & (ev < 5e-4)) >= 0.99, (np.sort(ev)[-5:], np.sort(eq)[-5:])
  assert_allclose(q, c["qpos"][1:], rtol=0, atol=2e-5)
  assert_allclose(v, c["qvel"][1:], rtol=0, atol=1e-2)
  for k in np.argsort(ev)[-2:]:
    q64, v64 = _mjx_step_f64(m, c, k)
    assert_allclose(q64, c["qpos"][k + 1], rtol=0, atol=1e-9, err_msg=str(k))
    assert_allclose(v64, c["qvel"][k + 1], rtol=0, atol=1e-9, err_msg=str(k))


def test_mjx_rollout_matches_c_converged_options(converged):
  """Open loop under the recorded torques, converged options, all 200 steps (touch-down
  included): measured qpos error 7.8e-5, qvel 4.3e-3 (the second from the step-180 error of
  the test above; at B_a 20: 1.2e-5, 2.5e-4); asserted qpos atol 3e-4 (m, rad), qvel 5e-3 —
  float32 rounding amplified by the open-loop dynamics, not a model difference. The left foot lands here too, and (torques recorded under the fast options, replayed open
  loop) the right foot's contact breaks and re-forms from step ~158, so impact, lift-off and
  re-contact are all part of the comparison."""
  c, (q, v), _, _ = converged
  assert c["contact"][TOUCHDOWN_AFTER:, 2:].any()
  assert_allclose(q, c["qpos"][1:], rtol=0, atol=3e-4)
  assert_allclose(v, c["qvel"][1:], rtol=0, atol=5e-3)
