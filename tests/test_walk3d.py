"""M2 in 3D: MJX against C MuJoCo on its model, and its walk under the hand-written policies
(the sagittal LIP foot placement, the frontal LIP placement) on MJX and on C MuJoCo.

The torque sequence is recorded once from C MuJoCo running the 3D controller closed loop from
the standing start for N steps (double support, the left foot's lift-off, right single
support); MJX then steps from each recorded C state under the same torques ("teacher forced").
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from numpy.testing import assert_allclose

from mjxbiped import controller as ctl
from mjxbiped import controller3d as c3
from mjxbiped import kinematics3d as k3
from mjxbiped import policies, reference, robots, walk

N = 150
DURATION = 4.0


@pytest.fixture(scope="module")
def recorded():
  """C MuJoCo under the 3D controller closed loop (float32 controller, as MJX runs it)."""
  inst = walk.Instance(robot="m2_3d")
  p = robots.get_robot(*inst.variant)
  m = robots.build_model(p)
  g, gains = robots.geometry(p), jax.tree.map(jnp.float32, inst.gains())
  task = ctl.Task(*(jnp.float32(v) for v in (0.3, 0.3, 0.7, 0.4, 1.0)))
  pp = policies.lip_params(g, gains, task, jnp.asarray(p.lip, jnp.float32))
  # corr: None, the frontal formula; else a policy's outward correction to it
  step = jax.jit(lambda gs, q, v, corr=None: c3.step(
      ctl.FOOT_X, g, gains, task, gs, q, v, lambda o: policies.lip_foot_placement(pp, o) if corr is None else
      (policies.lip_foot_placement(pp, o), corr), float(m.opt.timestep)))
  qpos0, qvel0 = c3.standing_start(g, task, gains)
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:] = np.asarray(qpos0), np.asarray(qvel0)
  gs, rows = c3.init_gait(), dict(qpos=[], qvel=[], warm=[], ctrl=[], contacts=[])
  for _ in range(N):
    rows["qpos"].append(d.qpos.copy()), rows["qvel"].append(d.qvel.copy()), rows["warm"].append(d.qacc_warmstart.copy())
    gs, tau, _ = step(gs, jnp.asarray(d.qpos, jnp.float32), jnp.asarray(d.qvel, jnp.float32))
    d.ctrl[:] = np.asarray(tau, np.float64)
    rows["ctrl"].append(d.ctrl.copy())
    mujoco.mj_step(m, d)
    rows["contacts"].append(d.ncon)
  rows["qpos"].append(d.qpos.copy()), rows["qvel"].append(d.qvel.copy())
  return m, {k: np.array(v) for k, v in rows.items()}, step


def test_recorded_run_is_single_support_on_the_right_foot(recorded):
  """Premise: the left foot lifts off (4 contacts: the right foot's corners) and the body stays
  upright at the desired hip height."""
  _, c, _ = recorded
  assert (c["contacts"][40:N] == 4).all()
  assert np.abs(c["qpos"][:, 2] - 0.84).max() < 0.03
  roll = [float(k3.rpy(k3.quat_mat(jnp.asarray(q[3:7])))[0]) for q in c["qpos"]]
  assert np.abs(roll).max() < 0.05


def test_policy_correction_moves_the_lateral_target(recorded):
  """A policy's (sagittal, correction) puts the swing foot's lateral end position the correction
  outward of the frontal formula's, and a correction of 0 is the formula, along the recorded run."""
  _, c, step = recorded
  def ends(corr):
    gs, out = c3.init_gait(), []
    for q, v in zip(c["qpos"][:N], c["qvel"][:N]):
      gs, _, ev = step(gs, jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32), *(() if corr is None else (corr,)))
      out.append((bool(ev.stride_start), float(gs.y_end)))
    return np.array(out)
  formula, zero, wider = ends(None), ends(jnp.float32(0.0)), ends(jnp.float32(0.03))
  assert formula[:, 0].sum() >= 1  # a stride starts in the run
  np.testing.assert_array_equal(zero, formula)
  start = formula[:, 0] > 0
  assert_allclose(wider[start, 1] - formula[start, 1], 0.03, atol=1e-6)


def test_mjx_step_matches_c(recorded):
  """One mjx.step from each recorded C state: float32 rounding of the same model and solver
  (fast options), lift-off and the stance foot's corner contacts breaking and re-forming
  included. Measured: qvel error median 3.5e-6, max 2.7e-5; qpos max 7e-8. Asserted: every
  step within qpos 1e-6 / qvel 1e-4."""
  m, c, _ = recorded
  mx = mjx.put_model(m)
  f32 = lambda a: jnp.asarray(a, jnp.float32)

  def one(q, v, w, u):
    d = mjx.make_data(mx).replace(qpos=q, qvel=v, qacc_warmstart=w, ctrl=u)
    d = mjx.step(mx, d)
    return d.qpos, d.qvel
  q, v = jax.jit(jax.vmap(one))(f32(c["qpos"][:-1]), f32(c["qvel"][:-1]), f32(c["warm"]), f32(c["ctrl"]))
  eq = np.abs(np.asarray(q) - c["qpos"][1:]).max(1)
  ev = np.abs(np.asarray(v) - c["qvel"][1:]).max(1)
  assert eq.max() < 1e-6 and ev.max() < 1e-4, (np.sort(eq)[-5:], np.sort(ev)[-5:])


@pytest.fixture(scope="module")
def walked():
  # The variant's hip spacing ×1.1: at ×1.2 with these masses and lengths the LIP heuristic's
  # 0.7 m/s gait falls (results/explorations/frontal_3d_exploration.json).
  # The third: the capture plan (gains only: the same compiled batch).
  insts = [walk.Instance(robot="m2_3d"), walk.Instance(robot="m2_3d", mass_scale=1.15, length_scale=0.95,
                                                        hip_spacing_scale=1.1),
           walk.Instance(robot="m2_3d", frontal_plan="capture")]
  return insts, *walk.run_heuristic(insts, DURATION, record_every=25)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_walks_in_3d(walked, k):
  insts, records, series = walked
  r = records[k]
  assert not r["fell"], r
  assert 0.5 < r["mean_speed_mps"] < 0.85, r
  assert abs(r["mean_hip_height_m"] - 0.84 * insts[k].length_scale) < 0.03, r
  assert r["steps"] >= 8, r
  assert set(np.unique(series.state[k])) == {5, 6, 7, 8}
  q, v = series.qpos[k], series.qvel[k]
  rpy = np.array([k3.rpy(k3.quat_mat(jnp.asarray(x[3:7]))) for x in q])
  assert np.abs(rpy[:, :2]).max() < 0.1 and np.abs(rpy[:, 2]).max() < 0.2  # upright, heading along x
  assert np.abs(v[:, 1]).max() < c3.FRONTAL_BOUNDS[1]
  # The hip centre sways from side to side, stride by stride, within the feet's spacing.
  assert np.ptp(q[series.time[k] > 1.0, 1]) < 0.3


@pytest.mark.parametrize("k", [0, 2])
def test_c_mujoco_walks_like_mjx(walked, k):
  """The same instance on C MuJoCo (float64 controller) walks as MJX does: mean speed within 5 %,
  under either frontal plan."""
  insts, records, _ = walked
  c, _ = reference.walk_c(insts[k], DURATION)
  assert not c["fell"], c
  assert c["mean_speed_mps"] == pytest.approx(records[k]["mean_speed_mps"], rel=0.05)
  assert c["mean_hip_height_m"] == pytest.approx(records[k]["mean_hip_height_m"], abs=0.01)


def test_capture_plan_ankle_moves_the_cop_toward_the_dcm():
  """Under the capture plan the stance ankle roll's torque is −k_dcm M g ξ in single support (the
  CoP shifted toward the DCM by k_dcm of its offset ξ), within ±K M g (foot width / 2), and
  the stride plan's −B ẏ in double support; the stride plan ignores ξ."""
  capture, stride = (walk.Instance(robot="m2_3d", frontal_plan=p) for p in ("capture", "stride"))
  g = robots.geometry(robots.get_robot(*capture.variant))
  gains = capture.gains()
  weight = float(g.total_mass) * 9.81
  bound = gains.k_side * weight * float(g.half_width)
  torque = lambda gains, xi, single: float(c3.lateral_ankle_torque(g, gains, 0.1, xi, single))
  assert torque(gains, 0.01, True) == pytest.approx(-gains.k_dcm * weight * 0.01, rel=1e-5)
  assert torque(gains, -0.01, True) == pytest.approx(gains.k_dcm * weight * 0.01, rel=1e-5)
  assert torque(gains, 0.2, True) == pytest.approx(-bound, rel=1e-5)
  assert torque(gains, 0.01, False) == pytest.approx(-gains.b_ankle_roll * 0.1, abs=1e-6)
  assert torque(stride.gains(), 0.01, True) == pytest.approx(-stride.gains().b_ankle_roll * 0.1, abs=1e-6)


def test_planar_and_3d_robots_refused_in_one_batch():
  with pytest.raises(ValueError, match="cannot share a batch"):
    walk.build_batch([walk.Instance(robot="m2"), walk.Instance(robot="m2_3d")])
  with pytest.raises(ValueError, match="3D robot only"):
    walk.Instance(robot="m2", hip_spacing_scale=1.1).validate()
  with pytest.raises(ValueError, match="frontal_plan: 'm2' is planar"):
    walk.Instance(robot="m2", frontal_plan="capture").validate()
  with pytest.raises(ValueError, match="frontal_plan: unknown 'icp'"):
    walk.Instance(robot="m2_3d", frontal_plan="icp").validate()
  with pytest.raises(ValueError, match="feet collide"):
    walk.Instance(robot="m2_3d", hip_spacing_scale=0.5).validate()


def test_variants_stack_into_one_model():
  """Mass, length and hip-spacing variants of the 3D robot stack into one batched mjx.Model:
  each slice of every array leaf is its own compiled model's (derived quantities included)."""
  variants = [("m2_3d", 1.0, 1.0, 1.0), ("m2_3d", 1.2, 0.9, 1.0), ("m2_3d", 1.0, 1.0, 1.3)]
  own = [robots.build_model(robots.get_robot(*v)) for v in variants]
  batched = jax.tree.leaves(robots.stack_models(own))
  for i, m in enumerate(own):
    for lb, leaf in zip(batched, jax.tree.leaves(mjx.put_model(m))):
      np.testing.assert_array_equal(np.asarray(lb[i]), np.asarray(leaf))
  spacing = lambda m: m.body_pos[m.body("l_thigh").id][1] - m.body_pos[m.body("r_thigh").id][1]
  assert spacing(own[2]) == pytest.approx(1.3 * 0.184) and spacing(own[1]) == pytest.approx(0.9 * 0.184)
  assert own[1].body_subtreemass[1] == pytest.approx(1.2 * 25.0)
