"""Walking to a commanded speed (s3_speed): eq. 7 against each action's own stride's ẋ_d on a
scripted stride sequence across a change, schedules drawn per seed and trial, the schedule
parser and bad input refused before anything compiles, and a saved learner's replay under a
schedule equal to the training loop's greedy walk with learning off."""

import dataclasses
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import eval as eval_cli
import train
from mjxbiped import agent, checkpoint, experiment, learn, replay, speed, tracking, walk
from test_learn import _ev  # scripted stride events, as the credit tests use them

S3 = learn.IMPLEMENTATIONS["s3"]
S3_SPEED = learn.IMPLEMENTATIONS["s3_speed"]
BOUNDS = S3_SPEED.bounds
HP = agent.Hyper(alpha=1.0, gamma=0.0, epsilon=0.0, r_fail=-1.0)


def _credit(impl, script, in_force):
  """`credit` over one physics step per (events, ẋ_d of the stride in force) item, action k
  taken at the k-th stride start at the state (k, 0.1, 0.2, ẋ_d); applied updates as
  (step, action, target)."""
  none = learn.Pending(jnp.zeros(4), jnp.int32(-1), jnp.bool_(False))
  pending = waiting = none
  applied, taken = [], 0
  for i, (ev, v) in enumerate(script):
    new = learn.Pending(jnp.asarray([taken, 0.1, 0.2, v], jnp.float32), jnp.int32(taken), jnp.bool_(True))
    taken += bool(ev.stride_start)
    ups, pending, waiting = learn.credit(impl, HP, ev, jnp.bool_(False), jnp.zeros(3), new, pending, waiting,
                                         jnp.float32(in_force[i]))
    applied += [(i, int(p.a), round(float(t), 4)) for p, t, apply in ups if apply]
  return applied


def test_reward_uses_the_strides_own_desired_speed():
  """ẋ_d steps 0.5 → 0.9 at stride 2. Action 1 (taken at 0.5) is rewarded in stride 2, while 0.9
  is in force, with ẋ′ = 0.6 over its foot: −0.5 |0.6 − 0.5| = −0.05, not −0.15; action 2 (taken
  at 0.9) with ẋ′ 0.8: −0.05. S3 (constant ẋ_d) measures both against the speed it is given."""
  v = [0.5, 0.5, 0.5, 0.5, 0.9, 0.9, 0.9]  # ẋ_d of the stride in force at each step
  script = [
      (_ev(start=True), v[0]),                # 0: stride 0 (standing start): action 0
      (_ev(start=True), v[1]),                # 1: stride 1: action 1; action 0 waits
      (_ev(crossed=True, speed=0.55), v[2]),  # 2: COM over action 0's foot: −0.025
      (_ev(), v[3]),
      (_ev(start=True), v[4]),                # 4: stride 2 at 0.9: action 2; action 1 waits
      (_ev(crossed=True, speed=0.6), v[5]),   # 5: COM over action 1's foot
      (_ev(start=True, crossed=True, speed=0.8), v[6]),  # 6: action 3; action 2's foot at once
  ]
  assert _credit(S3_SPEED, script, v) == [(2, 0, -0.025), (5, 1, -0.05), (6, 2, -0.05)]
  assert _credit(S3, script, v) == [(2, 0, -0.025), (5, 1, -0.15), (6, 2, -0.05)]


def _drawn_sequence(seed, trial, d=speed.Drawn(0.5, 0.9, 3), n=12, evaluation=0):
  key = jax.random.fold_in(jax.random.key(0), seed)  # as experiment.setup keys a seed
  cmd = speed.command(speed.drawn(d), key)

  def stride(c, _):
    c = speed.advance(c, jnp.bool_(True), jnp.float32(0.0), trial, evaluation)
    return c, c.speed
  return np.asarray(jax.jit(lambda c: jax.lax.scan(stride, c, None, length=n)[1])(cmd))


def test_drawn_schedule_repeats_per_seed_and_differs_across_seeds_and_trials():
  a = _drawn_sequence(0, 1)
  assert np.array_equal(a, _drawn_sequence(0, 1))
  assert not np.array_equal(a, _drawn_sequence(1, 1)) and not np.array_equal(a, _drawn_sequence(0, 2))
  levels = a.reshape(4, 3)  # piecewise constant, a new value every 3 strides
  assert np.all(levels == levels[:, :1]) and len(set(levels[:, 0])) == 4
  assert np.all((a >= 0.5) & (a <= 0.9))


def test_evaluation_trials_draw_schedules_of_their_own():
  """An evaluation trial (target "frozen") walks neither its learning trial's schedule nor
  another evaluation's; evaluation 0 is the learning trial itself."""
  own = _drawn_sequence(0, 1)
  e1, e2 = _drawn_sequence(0, 1, evaluation=1), _drawn_sequence(0, 1, evaluation=2)
  assert np.array_equal(own, _drawn_sequence(0, 1, evaluation=0))
  assert not np.array_equal(e1, own) and not np.array_equal(e2, own) and not np.array_equal(e1, e2)
  assert not np.array_equal(e1, _drawn_sequence(0, 2)) and np.array_equal(e1, _drawn_sequence(0, 1, evaluation=1))
  assert np.all((e1 >= 0.5) & (e1 <= 0.9))


def test_restart_begins_the_next_trials_schedule():
  """After a failure mid-schedule, trial 2 starts from its own first value, as a fresh command would."""
  fresh = speed.command(speed.drawn(speed.Drawn(0.5, 0.9, 2)), jax.random.key(3))
  start = lambda c, trial: speed.advance(c, jnp.bool_(True), jnp.float32(0.0), trial)
  cmd = fresh
  for _ in range(5):
    cmd = start(cmd, 1)
  cmd = speed.restart(cmd, jnp.bool_(True))
  assert int(cmd.strides) == 0
  assert float(start(cmd, 2).speed) == float(start(fresh, 2).speed) != float(start(fresh, 1).speed)


def test_listed_schedule_by_stride_start_time():
  cmd = speed.command(speed.listed(speed.parse("0:0.5,10:0.9,20:0.6", BOUNDS)), jax.random.key(0))
  got = []
  for t, start in [(0.0, True), (9.99, False), (10.0, True), (15.0, True), (20.5, False), (21.0, True)]:
    cmd = speed.advance(cmd, jnp.bool_(start), jnp.float32(t), 1)
    got.append(round(float(cmd.speed), 4))
  assert got == [0.5, 0.5, 0.9, 0.9, 0.9, 0.6]  # ẋ_d changes only where a stride starts


def test_parser_reads_pairs_names_and_files(tmp_path):
  assert speed.parse("0:0.5,10:0.9, 20:0.6", BOUNDS) == [(0.0, 0.5), (10.0, 0.9), (20.0, 0.6)]
  assert speed.parse("slow_fast", BOUNDS)[-1] == (40.0, 0.9)
  f = tmp_path / "s.txt"
  f.write_text("# time speed\n0:0.7\n5:0.8  # faster\n")
  assert speed.parse(str(f), BOUNDS) == [(0.0, 0.7), (5.0, 0.8)]


@pytest.mark.parametrize("text, needle", [
    ("", "empty"), ("  ,", "empty"), ("0:0.5,10:0.6,5:0.7", "strictly increasing"), ("0:0.5,0:0.6", "strictly increasing"),
    ("0:-0.5", "positive"), ("0:0.5,5:0", "positive"), ("0:1.5", "outside the failure bounds"),
    ("5:0.5", "first time must be 0"), ("0:0.5,10", "expected T:V"), ("0:fast", "expected T:V"),
    ("nowhere.txt", "neither"), ("0:nan", "positive")])
def test_parser_refuses(text, needle):
  with pytest.raises(ValueError, match=needle):
    speed.parse(text, BOUNDS)


def _constant_action_weights(spec, offsets, a):
  """CMAC weights whose greedy action is `a` (or the first action sharing all its tiles) in
  every state: 1 on the cells holding action a, 0 elsewhere."""
  cells = np.floor(a / spec.action_widths + np.asarray(offsets)[:, -1]).astype(int)
  w = np.zeros((spec.n_tilings, spec.tiles_per_tiling // spec.shape[-1], spec.shape[-1]), np.float32)
  w[np.arange(spec.n_tilings), :, cells] = 1.0
  return w.reshape(-1)


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
  """A checkpoint of two s3_speed learners whose CMACs pick T_s 0.26 s everywhere (learner 0)
  or the first action (learner 1); learner 0 walks 1.75 s, long enough for three commands."""
  cfg = train.resolve(train.parse_args(["--preset", "s3_speed", "--num-seeds", "2", "--max-trials", "1",
                                        "--speed-step", "constant"]))[0]  # the scripted walk below is at 0.25 m
  who = experiment.Learners.grid([walk.Instance(robot="m2", step_length=0.25)], 2)
  _, ln, _ = experiment.setup(cfg, who)
  spec = cfg.spec()
  w = np.stack([_constant_action_weights(spec, ln.agent.offsets[0], 3), np.zeros(spec.size, np.float32)])
  ln = ln._replace(agent=ln.agent._replace(weights=jnp.asarray(w)))
  ckpt = checkpoint.Checkpoints(tmp_path_factory.mktemp("run") / "checkpoints")
  ckpt.save(1, experiment._to_host(ln), experiment.fingerprint(cfg, who, 0, 1))
  return cfg, who, ckpt


SCHEDULE, SECONDS = "0:0.6,0.3:0.9,0.6:0.5", 2.0  # two changes of the command before learner 0 falls


@pytest.fixture(scope="module")
def mjx_walks(saved_run):
  """Both saved learners walked on MJX under SCHEDULE (one compile, shared by the tests)."""
  saved = replay.load(saved_run[2].directory)
  return tracking.run_learners(saved, [0, 1], [speed.listed(speed.parse(SCHEDULE, BOUNDS))], SECONDS)


def test_replay_under_a_schedule_is_the_training_loops_greedy_walk(saved_run, mjx_walks):
  """tracking.run_learners walks the saved CMACs under a listed schedule as learn.step walks
  them in one trial with updates off: the same time to the fall and the same stride starts,
  across two changes of the command."""
  cfg, who, ckpt = saved_run
  saved = replay.load(ckpt.directory)
  pairs = speed.parse(SCHEDULE, BOUNDS)
  metrics, log = mjx_walks
  env, ln, dt = experiment.setup(cfg, who)
  cmds = jax.tree.map(lambda c: jnp.broadcast_to(c, (2,) + c.shape), speed.listed(pairs))
  ln = ln._replace(agent=jax.tree.map(jnp.asarray, saved.agents), command=ln.command._replace(schedule=cmds))
  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(agent, "learn", lambda spec, state, *_: (state, jnp.float32(0.0)))
    # batch_fns' cache bypassed: the patched program must not serve other tests.
    _, advance = learn.batch_fns.__wrapped__(cfg, int(round(SECONDS / dt)), donate=False)
    ln = jax.device_get(advance(env, ln))
  assert all(m["fell"] for m in metrics) and np.all(ln.done)  # one trial each, to its fall
  np.testing.assert_allclose([m["walked_s"] for m in metrics], ln.curve[:, 0], rtol=0, atol=1e-6)
  for k in range(2):
    s = speed.strides(jax.tree.map(lambda x: x[k], log))
    starts = ln.log[k][ln.log[k][:, 0] == 1, 1]  # the training loop's stride starts in trial 1
    np.testing.assert_array_equal(np.asarray(log.time[k])[:len(starts)], starts)
    assert len(s["time"]) == len(starts) - 1  # the last stride ended in the fall
  given = np.asarray(log.commanded[0])[np.asarray(log.alive[0])]  # the strides begun before the fall
  np.testing.assert_allclose(sorted(set(given.tolist())), [0.5, 0.6, 0.9], rtol=1e-6)


def test_each_evaluation_walk_draws_a_schedule_of_its_own(saved_run):
  """learn.step hands each of a snapshot's walks (target "frozen") its number: from the nominal
  start and a shifted one they start their first stride at other ẋ_d than the learning trial,
  each the draw of its own number."""
  cfg, who, _ = saved_run
  cfg = dataclasses.replace(cfg, target="frozen", frozen_starts=(0.02,))
  env, ln, _ = experiment.setup(cfg, who)
  ln = ln._replace(probe=ln.probe._replace(on=jnp.ones_like(ln.probe.on), trial=jnp.ones_like(ln.probe.trial)))
  _, advance = learn.batch_fns.__wrapped__(cfg, 5, donate=False)
  out = jax.device_get(advance(env, ln))
  first = lambda k: float(speed.advance(jax.tree.map(lambda x: x[0], ln.command), jnp.bool_(True), jnp.float32(0.0), 1,
                                        k).speed)
  assert float(out.command.speed[0]) == first(0)
  np.testing.assert_array_equal(np.asarray(out.probe.command.speed[0]), [first(1), first(2)])
  assert len({first(0), first(1), first(2)}) == 3


def test_settled_strides_and_rms():
  c = np.asarray([0.5, 0.5, 0.5, 0.5, 0.5, 0.9, 0.9, 0.9, 0.9])
  assert speed.settled(c, 3).tolist() == [False, False, False, True, True, False, False, False, True]
  a = c + np.asarray([9, 9, 9, 0.1, -0.1, 9, 9, 9, 0.1])
  assert speed.rms(a, c, speed.settled(c, 3)) == pytest.approx(0.1)


@pytest.mark.parametrize("argv, needle", [
    (["--speed-range", "0.9,0.5"], "must exceed"), (["--speed-range", "0,0.9"], "positive"),
    (["--speed-range", "0.5,1.4"], "failure bounds"), (["--speed-range", "0.5"], "LO,HI"),
    (["--speed-every", "0"], "whole number of strides"), (["--tile-widths", "0.25,0.05,1.0"], "4 tile widths")])
def test_train_refuses_bad_speed_options(tmp_path, argv, needle):
  out = tmp_path / "run"
  with pytest.raises(SystemExit) as e:
    train.main(["--preset", "s3_speed", "--out", str(out)] + argv)
  assert re.search(needle, str(e.value)), e.value
  assert not out.exists()


@pytest.mark.parametrize("schedule, needle", [
    ("", "empty"), ("0:0.5,10:0.6,5:0.7", "strictly increasing"), ("0:-0.5", "positive"),
    ("0:1.4", "failure bounds")])
def test_eval_refuses_bad_schedules_before_compiling(saved_run, tmp_path, monkeypatch, schedule, needle):
  _, _, ckpt = saved_run
  def no_compile(*a, **k):
    raise AssertionError("compiled before refusing")
  monkeypatch.setattr(replay, "load", no_compile)
  monkeypatch.setattr(tracking, "run_learners", no_compile)
  with pytest.raises(SystemExit) as e:
    eval_cli.main(["--checkpoint", str(ckpt.directory), "--speed-schedule", schedule, "--out", str(tmp_path / "o")])
  assert re.search(needle, str(e.value)) and str(e.value).startswith("eval.py: error:"), e.value
  assert not (tmp_path / "o").exists()


def test_frozen_walk_is_the_first_trials_schedule_walked_greedily(saved_run):
  """A commanded run's closing frozen walk (replay.frozen) walks each learner under the schedule
  its first trial drew: as tracking walks that schedule listed stride by stride."""
  cfg, who, ckpt = saved_run
  saved = replay.load(ckpt.directory)
  _, ln, dt = experiment.setup(cfg, who)
  every_stride = speed.drawn(dataclasses.replace(cfg.command, every=1))  # so that 1.75 s see several commands
  cmds = jax.device_get(ln.command._replace(schedule=jax.tree.map(lambda c: jnp.stack([c, c]), every_stride)))
  walked, walks, *_ = replay.frozen(cfg, who, saved.agents, commands=cmds)
  assert not walks.any() and walked[0] > 1.0  # learner 0 walks 1.75 s
  seconds = SECONDS  # past learner 0's fall; the shapes of mjx_walks, whose programs are cached
  assert walked[0] < seconds
  env, _ = walk.build_batch(who.instances(), cfg.timestep, cfg.impl.bounds)
  _, log = speed.simulate(cfg.impl.action, replay.greedy(cfg), int(round(seconds / dt)),
                          tracking.max_strides(seconds), cfg.command.scale_step)(
      env, jax.tree.map(jnp.asarray, saved.agents), jax.tree.map(jnp.asarray, cmds))
  s = speed.strides(jax.tree.map(lambda x: np.asarray(x[0]), log))
  assert len(set(s["commanded"].tolist())) >= 2  # the drawn command changed on the way
  pairs = [(float(t), float(v)) for t, v in zip(s["time"], s["commanded"])]
  pairs = [p for i, p in enumerate(pairs) if i == 0 or p[1] != pairs[i - 1][1]]
  pairs[0] = (0.0, pairs[0][1])
  metrics, _ = tracking.run_learners(saved, [0, 1], [speed.listed(pairs)], seconds)
  np.testing.assert_allclose(metrics[0]["walked_s"], walked[0], atol=1e-6)


def test_uncommanded_replay_of_a_commanded_run_is_refused(saved_run, tmp_path, monkeypatch):
  _, _, ckpt = saved_run
  monkeypatch.setattr(replay, "walk_mjx", lambda *a, **k: pytest.fail("compiled before refusing"))
  with pytest.raises(SystemExit, match="--speed-schedule"):
    eval_cli.main(["--checkpoint", str(ckpt.directory), "--duration", "1", "--out", str(tmp_path / "o")])
  assert not (tmp_path / "o").exists()


def test_eval_tracks_every_learner_by_default(saved_run, tmp_path):
  _, _, ckpt = saved_run
  out = tmp_path / "o"
  eval_cli.main(["--checkpoint", str(ckpt.directory), "--speed-schedule", "0:0.6,1:0.8", "--duration", "2",
                 "--compare", str(ckpt.directory), "--out", str(out)])
  walkers = json.loads((out / "tracking.json").read_text())["walkers"]
  n = len(replay.load(str(ckpt.directory)).who)
  assert len(walkers) == 2 * n + 1  # the run, the run compared, the heuristic
  with pytest.raises(SystemExit, match="--learners picks"):
    eval_cli.main(["--checkpoint", str(ckpt.directory), "--speed-schedule", "0:0.6", "--learners", "0",
                   "--compare", str(ckpt.directory), "--out", str(tmp_path / "p")])


def test_c_mujoco_tracking_agrees_with_mjx_over_the_first_strides(saved_run, mjx_walks):
  """Under a schedule, C MuJoCo (controller and CMAC in float64) walks a saved learner as MJX
  does over its first strides: the same commands, stride starts and ẋ′ within tolerance, and
  the fall (learner 0 falls after 1.75 s, learner 1 after 0.9 s) within a few steps."""
  saved = replay.load(saved_run[2].directory)
  sched = [speed.listed(speed.parse(SCHEDULE, BOUNDS))]
  got = dict(mjx=mjx_walks, c=tracking.run_learners(saved, [0, 1], sched, SECONDS, "c"))
  for k in range(2):
    walked = [got[e][0][k]["walked_s"] for e in ("mjx", "c")]
    assert all(got[e][0][k]["fell"] for e in ("mjx", "c"))
    assert abs(walked[0] - walked[1]) <= 0.02, walked  # 10 steps of 0.002 s
  mjx, c = (speed.strides(jax.tree.map(lambda x: x[0], got[e][1])) for e in ("mjx", "c"))
  assert len(mjx["time"]) == len(c["time"]) >= 4
  np.testing.assert_array_equal(mjx["commanded"], c["commanded"])
  np.testing.assert_allclose(c["time"], mjx["time"], rtol=0, atol=0.004)  # two physics steps
  np.testing.assert_allclose(c["vpcom"][:3], mjx["vpcom"][:3], rtol=0, atol=0.01)  # before the fall sets in


def test_eval_tracks_on_c_mujoco(saved_run, tmp_path):
  _, _, ckpt = saved_run
  out = tmp_path / "o"
  eval_cli.main(["--checkpoint", str(ckpt.directory), "--speed-schedule", "0:0.6,1.5:0.8", "--duration", "2",
                 "--engine", "c", "--out", str(out)])
  record = json.loads((out / "tracking.json").read_text())
  assert record["engine"] == "c"
  heuristic = [w for w in record["walkers"] if w["policy"].startswith("LIP")]
  assert len(heuristic) == 1 and heuristic[0]["walked_whole"] and heuristic[0]["settled_strides"] > 0


def test_old_configs_load_with_the_default_schedule():
  d = dataclasses.asdict(learn.Config(implementation="s3"))
  del d["command"]
  assert learn.Config.from_dict(d) == learn.Config(implementation="s3")
