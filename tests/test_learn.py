"""Learning to walk end to end on CPU (a short target so it finishes fast), the trial
bookkeeping of a batch of learners, and bad configurations refused before anything compiles."""

import csv
import dataclasses
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import train
from mjxbiped import agent, cli, experiment, learn, replay, rollout, sharding, stats, walk

TARGET_S = 5.0
CFG = learn.Config(implementation="s1", max_trials=12, target_s=TARGET_S)
# Ankle control on (as the paper's S1) and a limp ankle, which learns more slowly: within 12
# trials the first reaches 5 s and the second, on these seeds, uses up its trial limit, so
# both ways of being done are exercised (with the ankle on, seeds 0 and 2 reach 5 s at trial 6;
# limp, seed 1 would reach it at trial 10).
WHO = experiment.Learners((walk.Instance(), walk.Instance(ankle_control=False)), cond=(0, 0, 1, 1),
                          seeds=(0, 2, 0, 2))
ON = [k for k in range(len(WHO)) if WHO.cond[k] == 0]
LIMP = [k for k in range(len(WHO)) if WHO.cond[k] == 1]
CHUNK_S = 5.0
REAL_RUN = experiment.run  # kept: `no_compile` replaces experiment.run


def frozen_view(ln):
  """What a done learner must no longer change."""
  return jax.device_get(dict(trial=ln.trial, done=ln.done, ttt=ln.trials_to_target, curve=ln.curve,
                             weights=ln.agent.weights, log=ln.log, log_n=ln.log_n, last_walked=ln.last.walked))


def run_recorded(cfg, who):
  """experiment.run, keeping the batch after every chunk and the jitted advance for later."""
  rec = dict(snapshots=[])
  real = learn.batch_fns

  def batch_fns(cfg_, chunk_steps, donate=True):
    init, advance = real(cfg_, chunk_steps, donate)

    def recorded(*args):
      out = advance(*args)
      rec["snapshots"].append(frozen_view(out))
      rec["args"] = args[:1]  # the env
      rec["advance"] = advance
      return out
    return init, recorded

  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(learn, "batch_fns", batch_fns)
    ln, info = experiment.run(cfg, who, chunk_s=CHUNK_S)
  return ln, info, rec


def as_run_put(ln):
  """The batch on the run's one-device mesh, as `experiment.run` puts it: the chunk program the
  run compiled serves it (a batch placed otherwise compiles another)."""
  return sharding.put(jax.device_put(ln, may_alias=False), sharding.mesh(1))  # a copy: the chunk donates it


@pytest.fixture(scope="module")
def trained():
  return run_recorded(CFG, WHO)


@pytest.fixture(scope="module")
def not_learning():
  """The same batch with every TD update dropped: the contrast to `trained`."""
  def no_update(spec, state, hyper, x, action, tgt, apply):
    return state, jnp.float32(0.0)
  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(agent, "learn", no_update)
    return run_recorded(dataclasses.replace(CFG, max_trials=3), WHO)


# --- learning ---------------------------------------------------------------------------------


def improved(curve):
  """Later trials walk longer than the first: the best at least twice as long, and on average
  longer (a learner avoids the actions that led to falls)."""
  ran = curve[~np.isnan(curve)]
  first, later = ran[0], ran[1:]
  return later.max() >= 2 * first and later.mean() > first


def test_walking_improves_over_trials(trained):
  ln, info, _ = trained
  curve = ln.curve
  first = curve[:, 0]
  # Trial 1 runs on all-zero weights: every stride takes action 0 (ties go to the first), so
  # the seed's tilings do not matter yet and trial 1 is the same for every seed of a condition.
  for ks in (ON, LIMP):
    assert np.all(first[ks] == first[ks[0]]), first
    assert first[ks[0]] < 1.0  # foot placement 0 falls within a second
  for k in range(len(WHO)):
    assert improved(curve[k]), (k, curve[k])
  # With the ankle on, every learner reaches the target, over 5 times trial 1's walk.
  for k in ON:
    assert 1 < ln.trials_to_target[k] <= CFG.max_trials, curve[k]
    assert curve[k, ln.trials_to_target[k] - 1] >= TARGET_S - 1e-3
  assert not info["stopped_early"]


def test_without_updates_every_trial_repeats_the_first(trained, not_learning):
  """The improvement comes from the TD updates: dropping them, each trial (a fresh standing
  start, greedy on unchanged weights) walks exactly as the first did."""
  ln0, info0, _ = not_learning
  ln, _, _ = trained
  assert np.all(ln0.done) and np.all(ln0.trials_to_target == 0) and np.all(ln0.trial == 3)
  np.testing.assert_array_equal(ln0.curve, np.repeat(ln0.curve[:, :1], 3, axis=1))
  np.testing.assert_array_equal(ln0.curve[:, 0], ln.curve[:, 0])
  np.testing.assert_array_equal(ln0.agent.weights, 0.0)
  assert not any(improved(c) for c in ln0.curve)  # the criterion of learning can fail


# --- bookkeeping ------------------------------------------------------------------------------


def test_curves_and_trials_to_target(trained):
  ln, _, _ = trained
  assert np.all(ln.done)
  for k in range(len(WHO)):
    c, n, ttt = ln.curve[k], int(ln.trial[k]), int(ln.trials_to_target[k])
    assert np.all(np.isfinite(c[:n])) and np.all(np.isnan(c[n:])), (n, c)
    assert np.all(c[:n] > 0)
    reached = np.flatnonzero(c >= TARGET_S - 1e-3)
    if ttt:
      # The first trial walking the target, and the last one run: the learner stops there.
      assert reached[0] + 1 == ttt == n, (ttt, c)
      np.testing.assert_allclose(c[ttt - 1], TARGET_S, atol=0.003)
      assert np.all(c[: ttt - 1] < TARGET_S)
    else:
      assert reached.size == 0 and n == CFG.max_trials, c
  assert all(ln.trials_to_target[k] > 0 for k in ON)
  assert all(ln.trials_to_target[k] == 0 for k in LIMP), "expected the limp ankle to use up its trials"


def test_done_learners_stop_counting(trained):
  ln, info, rec = trained
  snaps = rec["snapshots"]
  assert len(snaps) * int(round(CHUNK_S / info["dt"])) * len(WHO) == info["total_physics_steps"]
  # Learners done early kept stepping in the batch for later chunks without changing.
  done_at = [next(i for i, s in enumerate(snaps) if s["done"][k]) for k in range(len(WHO))]
  assert min(done_at) < len(snaps) - 1, done_at
  for k, i in enumerate(done_at):
    for s in snaps[i + 1:]:
      for name in s:
        np.testing.assert_array_equal(s[name][k], snaps[i][name][k], err_msg=f"learner {k}: {name}")
  # And one more chunk after the run changes nothing for any of them.
  more = frozen_view(rec["advance"](*rec["args"], as_run_put(ln)))
  for name, v in frozen_view(ln).items():
    np.testing.assert_array_equal(more[name], v, err_msg=name)


def table_copies(hlo: str, shape) -> list[str]:
  """Instructions of compiled HLO text that copy a whole f32 array of `shape`."""
  dims = ",".join(map(str, shape))
  return re.findall(rf"= f32\[{dims}\]\{{[0-9,]*\}} copy\(.*", hlo)


def test_cmac_tables_updated_in_place(trained):
  # Reading the weights in several places once made XLA copy every learner's whole table
  # twice per physics step (half the throughput with 32 tilings); the chunk must scatter
  # its updates in place.
  ln, _, rec = trained
  hlo = rec["advance"].lower(*rec["args"], as_run_put(ln)).compile().as_text()
  assert "scatter" in hlo
  assert table_copies(hlo, ln.agent.weights.shape) == []


def test_stride_log(trained):
  ln, _, _ = trained
  actions = np.asarray(CFG.impl.actions, np.float32)
  for k in range(len(WHO)):
    log, n = ln.log[k], int(ln.log_n[k])
    assert 0 < n <= CFG.stride_log
    assert np.all(np.isfinite(log[:n])) and np.all(np.isnan(log[n:]))
    trial, t, u, _ = log[:n].T
    assert np.all(np.diff(trial) >= 0) and trial[0] == 1 and trial[-1] <= ln.trial[k]
    assert np.all(t < CFG.stride_log_window) and np.all(np.isin(u, actions))
    assert np.all(u[trial == 1] == actions[0])  # zero weights: action 0 throughout trial 1


def test_summary_records(trained, tmp_path):
  ln, info, _ = trained
  records = experiment.summary(CFG, WHO, ln, info["dt"])
  # A 3D robot's hip spacing and frontal plan, a gain law other than the nominal one and
  # disturbances: not in these records (left out at their defaults).
  swept = [n for n in cli.SWEPT if n not in ("hip_spacing_scale", "frontal_plan", "gain_law", *walk.PERTURB_DEFAULTS)]
  fields = {"learner", "seed", "condition", "implementation", *swept, "trials_to_target",
            "success", "done", "trials_run", "max_trials", "fell", "walked_s", "distance_m", "mean_speed_mps",
            "mean_hip_height_m", "steps", "mean_step_length_m", "sim_s", "cause", "trial_causes"}
  assert len(records) == len(WHO)
  for k, r in enumerate(records):
    assert set(r) == fields, set(r) ^ fields
    inst = WHO.conditions[WHO.cond[k]]
    assert (r["learner"], r["seed"], r["condition"], r["implementation"]) == (k, WHO.seeds[k], WHO.cond[k], "s1")
    assert all(r[f] == getattr(inst, f) for f in swept)
    # Every trial that fell says why (the bounds of eq. 3 it crossed), one that walked does not;
    # the walking metrics' cause is the last trial's.
    ran = r["trials_run"]
    names = [rollout.cause_name(c) for c in ln.causes[k, :ran]]
    walked = ln.curve[k, :ran] >= TARGET_S - 1e-3
    assert all((n == "none") == w for n, w in zip(names, walked)), (names, ln.curve[k, :ran])
    assert set(names) <= {"none", "V_l", "V_u", "Z_l", "V_l+Z_l", "V_u+Z_l"}
    assert r["trial_causes"] == stats.cause_tally(names) and r["cause"] == names[-1]
    assert sum(r["trial_causes"].values()) == ran - r["success"]
    # The simulated time until done: every trial run, and the step of each fall.
    assert r["sim_s"] == pytest.approx(np.nansum(ln.curve[k]) + 0.002 * (r["trials_run"] - r["success"]), abs=1e-3)
    ttt = int(ln.trials_to_target[k])
    assert r["trials_to_target"] == (ttt or None) and r["success"] == (ttt > 0)
    assert r["done"] is True and r["max_trials"] == CFG.max_trials
    assert r["trials_run"] == int(ln.trial[k])
    # The walking metrics are those of the last trial run: it fell unless it reached the target.
    np.testing.assert_allclose(r["walked_s"], ln.curve[k, r["trials_run"] - 1], atol=1e-4)
    assert r["fell"] == (not r["success"])
    assert r["steps"] > 0 and r["distance_m"] > 0
  # The long-form curves: one row per trial run.
  experiment.write_curves(tmp_path / "c.csv", WHO, ln)
  rows = list(csv.DictReader(open(tmp_path / "c.csv")))
  assert len(rows) == sum(r["trials_run"] for r in records)
  assert [int(r["trial"]) for r in rows if r["learner"] == "0"] == list(range(1, records[0]["trials_run"] + 1))
  assert [r["cause"] for r in rows if r["learner"] == "0"] == [rollout.cause_name(c) for c in
                                                              ln.causes[0, :records[0]["trials_run"]]]


# --- the frozen target --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def frozen_target(trained):
  """The same learners under target "frozen", and the final greedy policies of both runs
  walked with learning off (`replay.frozen`, one batch): (learner batch, info, the paper run's
  replay.Frozen, this run's)."""
  ln, info = REAL_RUN(dataclasses.replace(CFG, target="frozen"), WHO, chunk_s=CHUNK_S)
  twice = experiment.Learners(WHO.conditions, WHO.cond * 2, WHO.seeds * 2)
  agents = jax.tree.map(lambda a, b: np.concatenate([a, b]), trained[0].agent, ln.agent)
  both = replay.frozen(CFG, twice, agents)
  half = lambda part: replay.Frozen(*(x[part] for x in both))
  return ln, info, half(slice(len(WHO))), half(slice(len(WHO), None))


def test_frozen_target_finishes_at_or_after_the_papers_count(trained, frozen_target):
  paper, _, _ = trained
  ln, info, paper_frozen, frozen = frozen_target
  paper_walks, walks = paper_frozen.walks, frozen.walks
  ttt, ttf = np.asarray(ln.trials_to_target), np.asarray(ln.trials_to_frozen)
  # The paper's count stays: the same learning trials up to the first that walks the target,
  # and the same simulated time to it.
  np.testing.assert_array_equal(ttt, paper.trials_to_target)
  for k in range(len(WHO)):
    np.testing.assert_array_equal(ln.curve[k, :ttt[k]], paper.curve[k, :ttt[k]])
  np.testing.assert_array_equal(ln.paper_steps, paper.steps)
  assert np.all(ln.steps >= ln.paper_steps)
  assert np.all((ttf == 0) | (ttf >= ttt)) and np.all(ttt[ttf > 0] > 0), (ttt, ttf)
  # The first snapshot, taken as the first trial walked the target, holds the paper run's final
  # weights: done there where that policy walks with learning off, later or not at all where it falls.
  reached = ttt > 0
  np.testing.assert_array_equal((ttf == ttt)[reached], paper_walks[reached])
  np.testing.assert_array_equal(ln.probe.rounds[reached & (ttf == ttt)], 1)
  assert np.any(reached & ~paper_walks), "premise: a paper success whose frozen policy falls"
  assert np.any(ttf > ttt), "premise: a learner that needed more trials under the frozen target"
  # Done under this target means the policy kept is the snapshot that walked; otherwise the
  # trial limit was used up, or the learner stalled.
  assert np.all(ln.done) and not info["stopped_early"]
  np.testing.assert_array_equal(walks[ttf > 0], True)
  assert np.all((ln.trial[ttf == 0] == CFG.max_trials) | ln.stalled[ttf == 0])
  assert not np.any(ln.stalled[ttf > 0])
  for k in np.flatnonzero(ttf):  # learning went on beside the snapshot's walks
    assert ln.trial[k] >= ttf[k] and np.all(np.isfinite(ln.curve[k, :ttf[k]]))


def test_a_stalled_learner_stops(frozen_target):
  """Patience 1: a learner stops at the first learning trial that walks the target while its
  snapshot has not (the same learners, until then, as under the default)."""
  cfg = dataclasses.replace(CFG, target="frozen", patience=1)
  ln, _ = REAL_RUN(cfg, WHO, chunk_s=CHUNK_S)
  ref = frozen_target[0]
  ttt, ttf = np.asarray(ln.trials_to_target), np.asarray(ln.trials_to_frozen)
  np.testing.assert_array_equal(ttt, ref.trials_to_target)
  # Where the first snapshot walked, nothing changes; where it fell, the learner stalled at its
  # next walking learning trial, or kept failing to the trial limit.
  first = np.asarray(ref.trials_to_frozen) == ttt
  np.testing.assert_array_equal(ttf[first & (ttt > 0)], ttt[first & (ttt > 0)])
  assert np.all(ln.stalled | (ttf > 0) | (ln.trial == CFG.max_trials))
  assert np.any(ln.stalled), "premise: a learner that stalled"
  assert np.all(ln.steps[ln.stalled] <= ref.steps[ln.stalled])


def test_further_frozen_starts_finish_at_or_after_the_papers_count(frozen_target):
  """With evaluation starts at initial speeds v0 ± 0.05 too, a learner is done only where its
  snapshot walks from all three; learning trials then move to where a snapshot fell."""
  starts = (-0.05, 0.05)
  cfg = dataclasses.replace(CFG, target="frozen", frozen_starts=starts)
  ln, _ = REAL_RUN(cfg, WHO, chunk_s=CHUNK_S)
  ttt, ttf = np.asarray(ln.trials_to_target), np.asarray(ln.trials_to_frozen)
  np.testing.assert_array_equal(ttt, frozen_target[0].trials_to_target)
  assert np.all((ttf == 0) | (ttf >= ttt))
  assert np.any(ttf > 0), "premise: a learner done under the further starts"
  assert np.any(ln.start > 0), "premise: a snapshot that fell from a shifted start"
  # The kept policies from the shifted starts, in one batch of the fixture's size (no new
  # compile); from the nominal start the evaluation walked, and a done learner no longer learns.
  dvs, n_c = starts, len(WHO.conditions)
  shifted = tuple(dataclasses.replace(c, initial_speed=c.initial_speed + dv) for dv in dvs for c in WHO.conditions)
  who = experiment.Learners(shifted, tuple(c + j * n_c for j in range(len(dvs)) for c in WHO.cond), WHO.seeds * len(dvs))
  walks = replay.frozen(CFG, who, jax.tree.map(lambda a: np.concatenate([a] * len(dvs)), ln.agent)).walks
  np.testing.assert_array_equal(walks.reshape(len(dvs), -1)[:, ttf > 0], True)


def test_frozen_starts_are_refused_without_the_frozen_target():
  with pytest.raises(ValueError, match="frozen_starts: further evaluation starts need the target 'frozen'"):
    dataclasses.replace(CFG, frozen_starts=(0.02,)).validate()
  with pytest.raises(ValueError, match="non-zero, within"):
    dataclasses.replace(CFG, target="frozen", frozen_starts=(0.0,)).validate()


def test_summary_records_the_frozen_policy(frozen_target):
  ln, info, _, frozen = frozen_target
  records = experiment.summary(dataclasses.replace(CFG, target="frozen"), WHO, ln, info["dt"], frozen)
  for k, r in enumerate(records):
    ttf = int(ln.trials_to_frozen[k])
    assert r["trials_to_frozen"] == (ttf or None) and r["stalled"] == bool(ln.stalled[k])
    assert r["sim_s"] == pytest.approx(ln.steps[k] * info["dt"]) and r["sim_s"] >= r["sim_s_to_target"] > 0
    assert r["evaluation_rounds"] == int(ln.probe.rounds[k])
    assert r["frozen_success"] == bool(frozen.walks[k]) and r["frozen_walked_s"] == pytest.approx(frozen.walked_s[k])
    assert r["frozen_success"] == (r["frozen_walked_s"] >= TARGET_S - 1e-6)
    assert r["gait_period"] is r["gait_speed_swing_mps"] is None  # 5 s: fewer strides than a gait is read from


# --- refused before compiling -----------------------------------------------------------------


@pytest.fixture
def no_compile(monkeypatch):
  """Anything that gets as far as building models or programs fails the test."""
  def boom(*a, **k):
    raise AssertionError("got past validation")
  monkeypatch.setattr(walk, "build_batch", boom)
  monkeypatch.setattr(experiment, "run", boom)


@pytest.mark.parametrize("change,needle", [
    (dict(implementation="s9"), "implementation"),
    (dict(max_trials=0), "max_trials"),
    (dict(target_s=0.0), "target_s"),
    (dict(alpha=-0.1), "alpha"),
    (dict(alpha=0.0), "alpha"),
    (dict(epsilon=2.0), "epsilon"),
    (dict(epsilon=-0.1), "epsilon"),
    (dict(stride_log=-1), "stride_log"),
    (dict(offsets="grid"), "offsets"),
    (dict(target="first"), "target"),
    (dict(initial_q=0.1), "initial_q"),
    (dict(initial_q=-1.5), "initial_q"),
    (dict(initial_q=float("nan")), "initial_q"),
    (dict(cmac=learn.CmacLayout(n_tilings=0)), "n_tilings"),
    (dict(cmac=learn.CmacLayout(action_tile=0)), "action_tile"),
    (dict(cmac=learn.CmacLayout(action_tile=(6, 0))), "action_tile"),
    (dict(cmac=learn.CmacLayout(width=(0.5, 0.0, 1.0))), "width"),
])
def test_config_refused(change, needle):
  cfg = learn.Config(**change)
  with pytest.raises(ValueError, match=needle):
    cfg.validate()
  with pytest.raises(ValueError, match=needle):
    learn.make(cfg)
  with pytest.raises(ValueError, match=needle):
    learn.batch_fns(cfg, 10)


@pytest.mark.parametrize("change,needle", [
    (dict(actions=()), "non-empty"),
    (dict(actions=(0.1, 0.0)), "increasing"),
    (dict(actions=(0.0, 0.1, 0.1)), "increasing"),
    (dict(gamma=1.0), "gamma"),
    (dict(gamma=-0.1), "gamma"),
    (dict(myopic=True, k_r=0.5), "myopic"),  # s1's gamma 0.9 with eq. 7's reward
])
def test_implementation_refused(monkeypatch, no_compile, change, needle):
  bad = dataclasses.replace(learn.IMPLEMENTATIONS["s1"], **change)
  monkeypatch.setitem(learn.IMPLEMENTATIONS, "bad", bad)
  cfg = learn.Config(implementation="bad")
  with pytest.raises(ValueError, match=needle):
    cfg.validate()
  with pytest.raises(ValueError, match=needle):
    REAL_RUN(cfg, WHO)  # validates before building anything (build_batch would fail the test)


def test_implementations_valid():
  """Each implementation validates with the default layout (one that tiles ẋ_d too: a fourth width)."""
  for name, impl in learn.IMPLEMENTATIONS.items():
    base = learn.CmacLayout()
    layout = dataclasses.replace(base, width=(*base.width, 0.4)) if impl.commanded else base
    learn.Config(implementation=name, cmac=layout).validate()


def test_num_seeds_refused():
  with pytest.raises(ValueError, match="num_seeds"):
    experiment.Learners.grid([walk.Instance()], num_seeds=0)


@pytest.mark.parametrize("argv,needle", [
    (["--preset", "nope"], "preset"),
    (["--implementation", "s9"], "implementation"),
    (["--robot", "atlas"], "robot"),
    (["--swing-time", "0.1"], "swing_time"),
    (["--ankle-gain", "-5"], "ankle_gain"),
    (["--tilings", "0"], "tilings"),
    (["--action-tile", "0"], "action_tile"),
    (["--action-tile", "6,0"], "action_tile"),
    (["--action-tile", "6,x"], "action-tile"),
    (["--num-seeds", "0"], "num[-_]seeds"),
    (["--max-trials", "0"], "max[-_]trials"),
    (["--tile-widths", "1,2"], "tile-widths"),
    (["--tile-widths", "0.5,0,1"], "width"),
    (["--tile-widths", "a,b,c"], "tile-widths"),
    (["--alpha", "-1"], "alpha"),
    (["--epsilon", "2"], "epsilon"),
    (["--initial-q", "0.5"], "initial_q"),
    (["--offsets", "grid"], "offsets"),
    (["--log-learner", "99"], "log-learner"),
    (["--chunk-seconds", "0"], "chunk-seconds"),
    (["--min-batch", "0"], "min-batch"),
    (["--hip-spacing-scale", "1.2"], "hip_spacing_scale applies to a 3D robot only"),
    (["--robot", "m2_3d", "--hip-spacing-scale", "0.5"], "feet collide"),
    (["--robot", "m2,m2_3d"], "cannot share a batch"),
    (["--frontal", "learned"], "planar robots have none"),
])
def test_train_refuses_bad_command_line(tmp_path, capsys, no_compile, argv, needle):
  out = tmp_path / "run"
  with pytest.raises(SystemExit) as e:
    train.main(["--out", str(out)] + argv)
  assert re.search(needle, str(e.value)), e.value
  assert str(e.value).startswith("train.py: error:")
  assert not out.exists()  # refused before an output directory (or a compile)
  assert capsys.readouterr().out == ""


@pytest.mark.parametrize("preset", sorted(experiment.PRESETS))
def test_presets_resolve(preset):
  """Every preset is a valid config (resolving compiles nothing); the paper's rows use ≥ 64 seeds."""
  cfg, who, _, opt = train.resolve(train.parse_args(["--preset", preset]))
  assert cfg.max_trials >= (150 if preset == "s1_swing_sweep" else 100 if preset != "default" else 1)
  if preset.startswith("s"):
    assert opt["num_seeds"] >= 64


def test_ankle_gain_is_swept():
  """--ankle-gain takes the swept syntax and forms conditions like any other swept option."""
  _, who, swept, _ = train.resolve(train.parse_args(["--preset", "s1", "--ankle-gain", "20,160", "--num-seeds", "2"]))
  assert swept["ankle_gain"] == [20.0, 160.0]
  assert [c.ankle_gain for c in who.conditions] == [20.0, 160.0] and len(who) == 4


# --- credit assignment: which action each reward reaches, on scripted event sequences --------

HP = agent.Hyper(alpha=1.0, gamma=0.9, epsilon=0.0, r_fail=-1.0)


def _ev(start=False, crossed=False, speed=0.7, vpcom=0.7):
  f = jnp.float32
  return learn.ctl.Events(stride_start=jnp.bool_(start), obs=learn.ctl.StrideObs(f(speed), f(0.1), f(0.2)),
                          touchdown=jnp.bool_(False), step_length=f(0.0), vpcom_speed=f(vpcom),
                          crossed=jnp.bool_(crossed))


def _replay(impl, script, q_max=0.0):
  """Feeds `credit` one physics step per (events, fell) item, action k taken at the k-th stride
  start; returns the applied updates as (step, action, target)."""
  none = learn.Pending(jnp.zeros(3), jnp.int32(-1), jnp.bool_(False))
  pending = waiting = none
  applied, taken = [], 0
  for i, (ev, fell) in enumerate(script):
    new = learn.Pending(jnp.full(3, float(taken)), jnp.int32(taken), jnp.bool_(True))
    taken += bool(ev.stride_start)
    ups, pending, waiting = learn.credit(impl, HP, ev, jnp.bool_(fell), jnp.full(3, q_max, jnp.float32),
                                         new, pending, waiting, jnp.float32(0.7))
    for p, tgt, apply in ups:
      if apply:
        assert float(p.x[0]) == int(p.a)  # the state the action was taken at travels with it
        applied.append((i, int(p.a), round(float(tgt), 4)))
  return applied


def test_myopic_reward_reaches_the_action_whose_foot_the_com_passes():
  """Eq. 7: an action is rewarded with ẋ′ over the ankle of the foot it placed (next stride);
  the crossing in its own stride belongs to the previous action."""
  s3 = learn.IMPLEMENTATIONS["s3"]
  script = [
      (_ev(start=True), False),              # 0: trial's first stride: action 0
      (_ev(crossed=True, speed=0.5), False),  # 1: COM over the standing foot: nobody's
      (_ev(start=True), False),              # 2: action 1; action 0 waits
      (_ev(crossed=True, speed=0.9), False),  # 3: COM over action 0's foot: −0.5·0.2
      (_ev(start=True), False),              # 4: action 2; action 1 waits
      (_ev(start=True, vpcom=0.4), False),   # 5: action 1's foot never passed: last speed, −0.15
      (_ev(start=True, crossed=True, speed=1.0, vpcom=0.6), False),  # 6: action 4; action 2's
      # stride never passed either (last speed, −0.05), action 3's foot is passed at once (−0.15)
      (_ev(start=True), False),              # 7: action 5; action 4 waits
      (_ev(), True),                         # 8: fall: the waiting 4 and the pending 5 get R_f
      (_ev(start=True), False),              # 9: next trial's first stride: action 6, nothing owed
      (_ev(), True),                         # 10: fall before any crossing: action 6 only
  ]
  assert _replay(s3, script) == [(3, 0, -0.1), (5, 1, -0.15), (6, 2, -0.05), (6, 3, -0.15),
                                 (8, 4, -1.0), (8, 5, -1.0), (10, 6, -1.0)]


def test_delayed_reward_at_the_next_stride_start():
  """Eq. 3: the next stride start rewards the pending action with γ max Q(x′); a fall charges
  the pending action only; crossings play no part."""
  s1 = learn.IMPLEMENTATIONS["s1"]
  script = [(_ev(start=True), False), (_ev(crossed=True), False), (_ev(start=True), False),
            (_ev(), True), (_ev(start=True), False), (_ev(start=True), True)]
  assert _replay(s1, script, q_max=-0.5) == [(2, 0, -0.45), (3, 1, -1.0), (5, 2, -0.45), (5, 3, -1.0)]


def test_config_round_trips_through_json():
  """A saved config (dataclasses.asdict → JSON → from_dict) is the config, action tile cycle included."""
  cfg = learn.Config(cmac=learn.CmacLayout(width=(0.25, 0.05, 1.0), action_tile=(6, 21), n_tilings=32),
                     offsets="random", max_trials=90)
  back = learn.Config.from_dict(json.loads(json.dumps(dataclasses.asdict(cfg))))
  assert back == cfg and hash(back.spec()) == hash(cfg.spec())
  assert back.spec().action_tile == (6, 21)
  frozen = dataclasses.replace(cfg, target="frozen")
  assert learn.Config.from_dict(json.loads(json.dumps(dataclasses.asdict(frozen)))) == frozen
  # Saved before the target was an option: the paper's.
  old = {k: v for k, v in dataclasses.asdict(frozen).items() if k != "target"}
  assert learn.Config.from_dict(old) == cfg and cfg.target == "paper"
