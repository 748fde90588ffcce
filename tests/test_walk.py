"""Walking: both robots walk under the heuristic policy (one mixed batch, one compile), and
the command line refuses bad input before anything compiles."""

import json

import jax
import numpy as np
import pytest

import eval as eval_cli
from mjxbiped import robots, rollout, walk

DURATION = 4.0


@pytest.fixture(scope="module")
def walked():
  insts = [walk.Instance(robot="spring_flamingo"), walk.Instance(robot="m2"),
           walk.Instance(robot="spring_flamingo", mass_scale=1.2, length_scale=0.9)]
  records, series = walk.run_heuristic(insts, DURATION, record_every=25)
  return insts, records, series


@pytest.mark.parametrize("k,hip", [(0, 0.74), (1, 0.84), (2, 0.74 * 0.9)])
def test_walks(walked, k, hip):
  _, records, _ = walked
  r = records[k]
  assert not r["fell"], r
  np.testing.assert_allclose(r["walked_s"], DURATION, atol=1e-6)
  # From 0.4 m/s the first strides accelerate; over 4 s the mean is already near 0.7 m/s.
  assert 0.5 < r["mean_speed_mps"] < 0.85, r
  assert abs(r["mean_hip_height_m"] - hip) < 0.03, r
  assert r["steps"] >= 8, r
  assert 0.15 < r["mean_step_length_m"] < 0.4, r


def test_series(walked):
  _, _, series = walked
  n = int(DURATION / 0.002) // 25
  assert series.qpos.shape == (3, n, 9)
  assert np.all(np.isfinite(series.qpos)) and series.alive.all()
  assert set(np.unique(series.state)) == {5, 6, 7, 8}  # both supports and both hand-overs
  np.testing.assert_allclose(series.time[:, -1], DURATION, atol=1e-3)


def test_limp_ankle_is_a_different_controller():
  """A limp ankle changes the gait (same seedless start): the switch reaches the physics."""
  insts = [walk.Instance(), walk.Instance(ankle_control=False)]
  records, _ = walk.run_heuristic(insts, 1.0, record_every=0)
  assert records[0]["distance_m"] != records[1]["distance_m"]


def test_ankle_gain_reaches_the_physics():
  """--ankle-gain sets B_a per instance; its default is the robot's configured gain."""
  insts = [walk.Instance(), walk.Instance(ankle_gain=160.0), walk.Instance(robot="m2")]
  gains = walk.build_batch(insts)[0].gains
  np.testing.assert_array_equal(gains.b_ankle, [robots.SPRING_FLAMINGO.gains.b_ankle, 160.0, robots.M2.gains.b_ankle])
  for inst, k in zip(insts, range(3)):
    assert inst.gains().b_ankle == gains.b_ankle[k]
    assert inst.gains()._replace(b_ankle=0.0) == robots.ROBOTS[inst.robot].gains._replace(b_ankle=0.0)
  records, _ = walk.run_heuristic(insts[:2], 1.0, record_every=0)
  assert records[0]["distance_m"] != records[1]["distance_m"]


def test_scaled_gains_walk_the_light_short_corner():
  """Spring Flamingo at mass ×0.6, length ×0.8: under the nominal gains the explicit foot-flat
  damper tips the light foot and the walk ends by V_l within 0.2 s, before a step; the gains
  carried to the variant (robots.GAIN_LAWS) walk on. The nominal robot's scaled gains are its own."""
  corner = dict(mass_scale=0.6, length_scale=0.8)
  insts = [walk.Instance(**corner), walk.Instance(**corner, gain_law="scaled")]
  records, _ = walk.run_heuristic(insts, 1.0, record_every=0)
  assert records[0]["fell"] and records[0]["cause"] == "V_l" and records[0]["walked_s"] < 0.2, records[0]
  assert not records[1]["fell"], records[1]
  n, g = insts[0].gains(), insts[1].gains()
  assert g.b_foot == pytest.approx(n.b_foot * 0.6 * 0.8 ** 1.5) and g.k_z == pytest.approx(n.k_z * 0.6 / 0.8)
  assert g.b_ankle == pytest.approx(n.b_ankle * 0.6 * 0.8 ** 0.5) and g.k_toe == n.k_toe
  assert insts[1].lip() == pytest.approx(tuple(c * 0.8 ** 0.5 for c in insts[0].lip()))
  assert walk.Instance(gain_law="scaled").gains() == walk.Instance().gains()
  assert "gain_law" not in insts[0].record() and insts[1].record()["gain_law"] == "scaled"


def test_a_push_is_one_impulse_on_the_body_at_its_phase():
  """--push J: the walk is the undisturbed one until the stride after 10 touch-downs reaches half
  its swing time; in that physics step the hip speed jumps by about J over the robot's mass (the
  legs move with the body), and nowhere else. A slope tilts gravity; sensor noise is drawn per
  step from its seed, the same in float32 and float64."""
  insts = [walk.Instance(), walk.Instance(push=3.0)]
  (env, _), dt = walk.heuristic_inputs(insts)
  _, rec = walk.run_heuristic(insts, 5.0, record_every=1)
  v, t = np.asarray(rec.qvel[:, :, 0]), np.asarray(rec.time[0])
  differ = np.flatnonzero(np.abs(v[1] - v[0]) > 1e-6)
  assert differ.size, "premise: the push changed the walk"
  k = differ[0]
  jump = (v[1, k] - v[1, k - 1]) - (v[0, k] - v[0, k - 1])
  mass = float(env.geom.total_mass[0])
  assert 0.6 * 3.0 / mass < jump < 1.4 * 3.0 / mass, (jump, 3.0 / mass)
  state = np.asarray(rec.state[0])
  assert state[k] in (5, 6) and 2.0 < t[k] < 5.0  # in single support, a few seconds in
  # slope: gravity in the sagittal plane; noise: per step, per seed, engine-independent
  g = walk.build_batch([walk.Instance(slope=10.0)])[0].model.opt.gravity[0]
  np.testing.assert_allclose(g, [-9.81 * np.sin(np.radians(10)), 0.0, -9.81 * np.cos(np.radians(10))], rtol=1e-6)
  p = rollout.Perturb(*(np.float32(x) for x in (0, 0, 0.5, 10)), noise=np.float32(0.01), noise_seed=np.int32(4))
  q, qv = np.zeros(9, np.float32), np.zeros(9, np.float32)
  a = rollout.noisy(p, q, qv, 7)
  with jax.enable_x64(True):  # as the C MuJoCo replay computes
    b = rollout.noisy(p._replace(noise=np.float64(0.01)), q.astype(np.float64), qv.astype(np.float64), 7)
    assert b[0].dtype == np.float64
  np.testing.assert_allclose(np.asarray(a[0]), np.asarray(b[0]), rtol=1e-6)
  assert np.std(np.asarray(a[0])) > 0.003 and not np.allclose(a[0], rollout.noisy(p, q, qv, 8)[0])


@pytest.mark.parametrize("argv,needle", [
    (["--robot", "atlas"], "robot"),
    (["--gain-law", "stiff"], "gain_law: unknown 'stiff'"),
    (["--slope", "31"], "slope must lie within ±30 degrees, got 31.0"),
    (["--push", "5", "--push-phase", "1.5"], "push_phase must lie in [0, 1]"),
    (["--push", "nan"], "--push: nan is not finite"),
    (["--sensor-noise", "-0.01"], "sensor_noise must be >= 0, got -0.01"),
    (["--lateral-push", "5"], "lateral_push: 'spring_flamingo' is planar"),
    (["--push-stride", "-1"], "push_stride must be a whole number"),
    (["--ground-height", "-0.01"], "ground_height must lie in [0, 0.1] m, got -0.01"),
    (["--ground-height", "0.2"], "ground_height must lie in [0, 0.1] m, got 0.2"),
    (["--ground-height", "0.02", "--ground-seed", "-1"], "ground_seed must be a whole number >= 0"),
    (["--ground-height", "0.02", "--duration", "200"], "the uneven ground ends 149 m ahead"),
    (["--mass-scale", "1.2:0.8:3"], "mass-scale"),
    (["--length-scale", "0:1.1:3"], "length_scale"),
    (["--mass-scale", "-1"], "mass_scale"),
    (["--swing-time", "0.1"], "swing_time"),
    (["--length-scale", "0.9:1.1"], "length-scale"),
    (["--ankle-control", "maybe"], "ankle-control"),
    (["--ankle-gain", "-1"], "ankle_gain"),
    (["--ankle-gain", "nan"], "ankle-gain"),
    (["--duration", "-5"], "duration"),
    (["--timestep", "0"], "timestep"),
    # An option the mode does not use is refused, not ignored.
    (["--engine", "c", "--video", "w.mp4"], "--video: the heuristic on --engine c records no time series"),
    (["--engine", "c", "--plot-instance", "0"], "--plot-instance: the heuristic on --engine c"),
    (["--step", "3"], "--step needs --checkpoint"),
    (["--learners", "0"], "--learners needs --checkpoint"),
    (["--video-seconds", "5"], "--video-seconds applies only with --video"),
    (["--compare", "a/checkpoints"], "--compare applies only with --speed-schedule"),
    (["--checkpoint", "a/checkpoints", "--settle-strides", "2"], "--settle-strides applies only with --speed-schedule"),
    # Speed tracking walks at the run's own step and draws its own figure.
    *[(["--checkpoint", "a/checkpoints", "--speed-schedule", "slow_fast"] + extra, f"{extra[0]} does not apply with --speed-schedule")
      for extra in (["--timestep", "0.001"], ["--video", "w.mp4"], ["--plot-instance", "0"], ["--policy", "heuristic"])],
])
def test_bad_input_refused(tmp_path, capsys, argv, needle):
  out = tmp_path / "run"
  with pytest.raises(SystemExit) as e:
    eval_cli.main(["--out", str(out)] + argv)
  assert needle in str(e.value), e.value
  assert not out.exists()  # refused before anything was written or compiled


def test_existing_output_not_overwritten(tmp_path):
  out = tmp_path / "run"
  out.mkdir()
  (out / "metrics.json").write_text(json.dumps([{"kept": True}]))
  with pytest.raises(SystemExit) as e:
    eval_cli.main(["--out", str(out), "--duration", "0.1"])
  assert "overwrite" in str(e.value)
  assert json.loads((out / "metrics.json").read_text()) == [{"kept": True}]


def test_divergence_fails_only_its_instance():
  """An instance whose state goes non-finite fails and is put back at its start; the other
  instances of the batch walk on exactly as they would alone."""
  import jax
  import jax.numpy as jnp
  from mjxbiped import controller as ctl
  from mjxbiped import policies, rollout
  (env, pp), dt = walk.heuristic_inputs([walk.Instance()] * 2)
  gains = env.gains
  poisoned = env._replace(gains=gains._replace(k_z=gains.k_z.at[1].set(jnp.inf)))  # NaN torques on the first step
  fn = rollout.simulate(ctl.FOOT_X, policies.lip_foot_placement, 200)
  sim, _ = fn(poisoned, pp)
  clean, _ = fn(env, pp)
  m, c = jax.device_get(sim.metrics), jax.device_get(clean.metrics)
  assert not m.alive[1] and m.walked[1] == 0
  assert m.alive[0] and m.walked[0] == c.walked[0] == 200
  np.testing.assert_allclose(np.asarray(sim.data.qpos[0]), np.asarray(clean.data.qpos[0]), rtol=0, atol=1e-6)
  assert np.all(np.isfinite(np.asarray(sim.data.qvel)))  # the diverged one was restarted, not left NaN
