"""Saved learners replayed on C MuJoCo (float64 controller, state machine and CMAC lookup)
against their MJX replay (float32), over the first two strides of the committed S1 run.

The two engines' fast Newton solvers (1 iteration, 4 line searches) stop at different points
where the solve is not converged: the cold start and each touch-down (tests/test_physics.py).
Measured here (learners 0 and 3, 2026-12): qpos within 8.2e-5 up to the first touch-down at
0.30 s; then 3.5e-3 (a foot's angle at the impact) and up to 1.5e-2 by the third stride start
(0.78 s), the hip within 2.1e-3 m in x and 4e-4 m in z (asserted: 2e-4 up to the touch-down;
3e-2 and the hip 5e-3 m over both strides). Both choose the same actions at both
stride starts, and learner 3 falls in both at 0.72 s. Not every learner agrees so long: the
CMAC's greedy choice jumps at tile edges, and over the 64 learners the first stride whose
actions differ is the second for 8 of them, the seventh at the median
(results/frozen_replay/s1_cpu), while 63 of 64 walk 100 s or fall in both.
"""

import importlib.util
import json
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxbiped import experiment, replay, walk

REPO = pathlib.Path(__file__).resolve().parents[1]
LEARNERS = [0, 3]  # 3's greedy policy falls in its second stride, 0's walks on
DURATION = 0.76  # s: the first two strides (they begin at 0 and 0.39 s)
FIRST_TOUCHDOWN = 0.30  # s: the swing time


@pytest.fixture(scope="module")
def both():
  saved = replay.load(REPO / "tests/fixtures/s1_b20_run/checkpoints")
  insts = replay.instances(saved, LEARNERS, [{}])
  return {e: replay.evaluate(saved, LEARNERS, insts, DURATION, record_every=1, engine=e) for e in ("mjx", "c")}


def stride_starts(rec, i):
  """The samples that begin a stride while alive: the first, then each single support (paper
  states 5/6) after a hand-over (7/8)."""
  s, alive = np.asarray(rec.state[i]), np.asarray(rec.alive[i])
  return [j for j in [0] + [j for j in range(1, len(s)) if s[j] in (5, 6) and s[j - 1] in (7, 8)] if alive[j]]


def stride_actions(rec, i):
  """The action of each stride begun while alive."""
  return [float(np.asarray(rec.param[i])[j]) for j in stride_starts(rec, i)]


def test_c_replay_is_float64_c_mujoco(both):
  (recs, rec) = both["c"]
  assert all(r["engine"] == "c" for r in recs)
  assert rec.qpos.dtype == np.float64 and rec.param.dtype == np.float64  # the controller's state too
  assert both["mjx"][1].qpos.dtype == np.float32


def test_c_replay_agrees_with_mjx_over_the_first_strides(both):
  (rm, m), (rc, c) = both["mjx"], both["c"]
  t = np.asarray(m.time[0], np.float64)
  np.testing.assert_allclose(np.asarray(c.time[0])[:len(t)], t, atol=1e-5)  # MJX sums time in float32
  for i, k in enumerate(LEARNERS):
    alive = np.asarray(m.alive[i])[:c.qpos.shape[1]] & np.asarray(c.alive[i])
    n = int(alive.sum())
    assert n > 300, (k, n)  # both walk the first stride and into the second at least
    dq = np.abs(np.asarray(c.qpos[i][:n]) - np.asarray(m.qpos[i][:n], np.float64))
    first = t[:n] <= FIRST_TOUCHDOWN
    assert dq[first].max() < 2e-4, (k, dq[first].max())
    assert dq.max() < 3e-2, (k, dq.max())
    assert dq[:, :2].max() < 5e-3, (k, dq[:, :2].max())  # the hip, m
    assert stride_actions(c, i) == stride_actions(m, i), k
    assert len(stride_actions(m, i)) == 2
  # The fall of learner 3 in its second stride, in both, within a few steps of each other.
  assert rm[1]["fell"] and rc[1]["fell"] and abs(rm[1]["walked_s"] - rc[1]["walked_s"]) < 0.01
  assert rm[1]["cause"] == rc[1]["cause"] != "none", (rm[1]["cause"], rc[1]["cause"])  # the same bound of eq. 3
  assert not rm[0]["fell"] and not rc[0]["fell"] and rm[0]["cause"] == rc[0]["cause"] == "none"
  assert rm[0]["walked_s"] == rc[0]["walked_s"] == pytest.approx(DURATION)


def test_frozen_walk_keeps_its_strides(both):
  """The closing frozen walk (`replay.walk_strides`) keeps each stride start while alive: the
  action the recorded walk shows and ẋ⁺, the hip speed of the state the stride began from (the
  sample before its first; the standing start's 0.4 m/s for the first stride)."""
  saved = replay.load(REPO / "tests/fixtures/s1_b20_run/checkpoints")
  env, dt = walk.build_batch(replay.instances(saved, LEARNERS, [{}]), saved.cfg.timestep, saved.cfg.impl.bounds)
  agents = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[LEARNERS]), saved.agents)
  fn = replay.walk_strides(saved.cfg.impl.action, replay.greedy(saved.cfg), int(round(DURATION / dt)))
  _, log = jax.device_get(fn(env, agents))
  rec = both["mjx"][1]
  for i in range(len(LEARNERS)):
    actions, speeds = replay.last_strides(log, i)
    assert list(actions) == stride_actions(rec, i) and len(actions) == 2
    before = [0.4] + [float(np.asarray(rec.qvel[i])[j - 1, 0]) for j in stride_starts(rec, i)[1:]]
    np.testing.assert_allclose(speeds, before, atol=1e-5)


def test_eval_engine_c_replays_on_c_mujoco(tmp_path):
  """eval.py --checkpoint --engine c walks on C MuJoCo (it once replayed on MJX instead), at
  --timestep where given, and draws the C walk."""
  import eval as eval_cli
  out = tmp_path / "e"
  eval_cli.main(["--checkpoint", str(REPO / "tests/fixtures/s1_b20_run/checkpoints"), "--learners", "3",
                 "--duration", "1", "--engine", "c", "--timestep", "0.001", "--out", str(out)])
  (r,) = json.loads((out / "metrics.json").read_text())
  assert (r["learner"], r["engine"], r["timestep"]) == (3, "c", 0.001)
  assert r["fell"] and 0.6 < r["walked_s"] < 0.8  # learner 3's fall in its second stride, at half the step
  assert (out / "time_series.png").stat().st_size > 0


def test_eval_engine_c_draws_a_whole_walk(tmp_path):
  """A C MuJoCo walk to its end is drawn too: its time, summed step by step, put the stick
  diagram's last frame one past the samples (5 s: the last 2 s from 3.0 to 4.99999999999967)."""
  import eval as eval_cli
  out = tmp_path / "e"
  eval_cli.main(["--checkpoint", str(REPO / "tests/fixtures/s1_b20_run/checkpoints"), "--learners", "0",
                 "--duration", "5", "--engine", "c", "--out", str(out)])
  (r,) = json.loads((out / "metrics.json").read_text())
  assert not r["fell"] and r["engine"] == "c"
  assert all((out / name).stat().st_size > 0 for name in eval_cli.PLOTS)


def _study():
  spec = importlib.util.spec_from_file_location("frozen_replay_study", REPO / "scripts/frozen_replay_study.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def test_study_tallies_per_condition():
  study = _study()
  conds = [walk.Instance(robot=r, mass_scale=m) for r in ("spring_flamingo", "m2") for m in (0.7, 1.0)]
  who = experiment.Learners.grid(conds, num_seeds=2)
  labels = study.condition_labels(who, range(len(who)))
  # the robots' own ankle gains differ but go with the robot: not part of the label
  assert labels[::2] == ["robot=spring_flamingo, mass_scale=0.7", "robot=spring_flamingo, mass_scale=1.0",
                         "robot=m2, mass_scale=0.7", "robot=m2, mass_scale=1.0"]
  assert study.condition_labels(experiment.Learners.grid(conds[:1], 3), [0, 2]) == ["", ""]
  walks = [(1, 1, 1), (1, 0, 1), (0, 0, 0), (1, 1, 0)] + [(1, 1, 1)] * 4
  done = [True, True, False, True, True, False, True, True]
  rows = [dict(condition=c, walks=dict(zip(study.ENGINES, map(bool, w))), done=d) for c, w, d in zip(labels, walks, done)]
  table = study.by_condition(rows)
  assert [t["condition"] for t in table] == labels[::2]
  first = table[0]
  assert first["learners"] == 2 and first["done"] == 2
  assert first["walks_fraction"] == dict(mjx=1.0, c=0.5, mjx_half_dt=1.0)
  assert first["done_walks_fraction"] == first["walks_fraction"]
  second = table[1]  # one done, and that one walks but at half the step
  assert second["done"] == 1 and second["walks_fraction"] == dict(mjx=0.5, c=0.5, mjx_half_dt=0.0)
  assert second["done_walks_fraction"] == dict(mjx=1.0, c=1.0, mjx_half_dt=0.0)
  overall = study.tally(rows)
  assert overall["learners"] == 8 and overall["done"] == 6 and overall["walks_fraction"]["c"] == 6 / 8
  assert study.by_condition([dict(r, condition="") for r in rows]) == []
  no_target = study.tally([{k: v for k, v in r.items() if k != "done"} for r in rows])
  assert "done" not in no_target and "done_walks_fraction" not in no_target


def test_study_maps_a_mass_length_grid(tmp_path):
  study = _study()
  conds = [walk.Instance(mass_scale=m, length_scale=l) for m in (0.7, 1.0) for l in (0.9, 1.0, 1.1)]
  who = experiment.Learners.grid(conds, num_seeds=1)
  rows = [dict(learner=k, condition="", walks=dict(mjx=True, c=k % 2 == 0, mjx_half_dt=True), done=k != 5)
          for k in range(len(who))]
  paths = study.grid_maps(who, rows, 100.0, tmp_path)
  assert [p.name for p in paths] == ["grid_c_walks_spring_flamingo.png"] and paths[0].stat().st_size > 0
  assert study.grid_maps(experiment.Learners.grid(conds[:3], 1), rows[:3], 100.0, tmp_path) == []  # one mass
