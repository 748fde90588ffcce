"""Checkpoints: save/restore round trip, resume equal to an uninterrupted run (in process and
after `kill -9` of train.py), evaluation of saved learners, and every bad input refused with
a message instead of a traceback."""

import dataclasses
import json
import os
import pathlib
import random
import shutil
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import eval as eval_cli
import train
from mjxbiped import agent, checkpoint, experiment, learn, replay, walk

REPO = pathlib.Path(__file__).resolve().parents[1]
CFG = learn.Config(implementation="s1", max_trials=6, target_s=3.0)
# Seeds that reach the 3-s target within 6 trials (at trials 6, 5, 4, 5), so that a replay has
# a trained walk to repeat.
WHO = experiment.Learners((walk.Instance(), walk.Instance(mass_scale=1.1)), cond=(0, 0, 1, 1), seeds=(0, 2, 0, 3))
CHUNK_S = 1.0


def leaves_equal(a, b):
  key = lambda x: jax.random.key_data(x) if jax.numpy.issubdtype(x.dtype, jax.dtypes.prng_key) else x
  la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
  return len(la) == len(lb) and all(np.array_equal(np.asarray(key(x)), np.asarray(key(y)), equal_nan=True)
                                    for x, y in zip(la, lb))


class Interrupt(Exception):
  pass


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
  ckpt = checkpoint.Checkpoints(tmp_path_factory.mktemp("full") / "checkpoints")
  ln, info = experiment.run(CFG, WHO, chunk_s=CHUNK_S, checkpoints=ckpt, checkpoint_every=2)
  return ln, info, ckpt


def test_round_trip(tmp_path):
  _, ln, _ = experiment.setup(CFG, WHO)
  ln = ln._replace(trial=ln.trial + 3, key=jax.vmap(lambda k: jax.random.split(k)[0])(ln.key))
  ckpt = checkpoint.Checkpoints(tmp_path / "c")
  ckpt.save(7, ln, dict(a=1))
  fresh = experiment.setup(CFG, WHO)[1]
  got, meta = ckpt.restore(fresh, dict(a=1))
  assert meta["step"] == 7 and ckpt.steps() == [7]
  assert leaves_equal(got, ln) and not leaves_equal(fresh, ln)


def test_agents_read_from_a_state_of_another_structure(tmp_path):
  """Evaluation reads the CMACs by path: a checkpoint whose learner state has other fields (an
  older version's) still gives its agents, while a resume of it is refused."""
  from typing import Any, NamedTuple

  class Older(NamedTuple):  # another learner layout around the same agent
    sim: Any
    agent: Any
    prev_x: Any

  _, ln, _ = experiment.setup(CFG, WHO)
  trained = ln.agent._replace(weights=ln.agent.weights + 1.5)
  ckpt = checkpoint.Checkpoints(tmp_path / "c")
  ckpt.save(3, Older(ln.sim, trained, ln.trial), dict(a=1))
  fresh = experiment.setup(CFG, WHO)[1]
  got, meta = ckpt.restore_part(".agent", fresh.agent)
  assert meta["step"] == 3 and leaves_equal(got, trained) and not leaves_equal(fresh.agent, trained)
  with pytest.raises(checkpoint.CheckpointError, match="another structure"):
    ckpt.restore(fresh)
  with pytest.raises(checkpoint.CheckpointError, match="holds no .pending"):
    ckpt.restore_part(".pending", fresh.pending)


def test_committed_checkpoint_of_an_older_version_evaluates():
  """tests/fixtures/s1_b20_run (2026-12) predates the ankle-gain option and the learner's
  pending fields, and names its tiling offsets `random_offsets`: it loads with the B_a (20)
  and the offsets (random) it ran with, and its trained CMACs."""
  saved = replay.load(REPO / "tests/fixtures/s1_b20_run/checkpoints")
  assert len(saved.who) == 64 and {c.ankle_gain for c in saved.who.conditions} == {20.0}
  assert saved.cfg.offsets == "random"
  assert saved.agents.weights.shape[0] == 64 and np.abs(saved.agents.weights).max() > 0.1


def test_keeps_the_last_few(uninterrupted):
  ln, info, ckpt = uninterrupted
  assert info["chunks"] in ckpt.steps() and len(ckpt.steps()) <= 3
  assert all(s % 2 == 0 or s == info["chunks"] for s in ckpt.steps())


def test_resume_equals_uninterrupted(uninterrupted, tmp_path):
  full, info, _ = uninterrupted
  ckpt = checkpoint.Checkpoints(tmp_path / "checkpoints")
  calls = []

  def crash(i):  # dies after the third chunk, one chunk past the checkpoint at 2
    calls.append(i)
    if len(calls) == 3:
      raise Interrupt
  with pytest.raises(Interrupt):
    experiment.run(CFG, WHO, chunk_s=CHUNK_S, progress=crash, checkpoints=ckpt, checkpoint_every=2)
  assert ckpt.latest() == 2
  ln, info2 = experiment.run(CFG, WHO, chunk_s=CHUNK_S, checkpoints=ckpt, checkpoint_every=2, resume=True)
  assert info2["first_chunk"] == 2 and info2["chunks"] == info["chunks"]
  assert leaves_equal(ln, full)
  dt = info["dt"]
  assert experiment.summary(CFG, WHO, ln, dt) == experiment.summary(CFG, WHO, full, dt)


def test_another_run_refused(uninterrupted):
  _, _, ckpt = uninterrupted
  other = experiment.Learners.grid([walk.Instance(), walk.Instance(mass_scale=1.1)], num_seeds=2, first_seed=5)
  chunk = int(round(CHUNK_S / 0.002))
  like = experiment.setup(CFG, other)[1]
  with pytest.raises(checkpoint.CheckpointError, match="'seeds' differs"):
    ckpt.restore(like, experiment.fingerprint(CFG, other, 0, chunk, len(other)))


def test_torn_save_leaves_the_previous_usable(uninterrupted, tmp_path):
  """A kill during a save leaves orbax's temporary folder; the latest complete step is used."""
  _, info, ckpt = uninterrupted
  d = tmp_path / "checkpoints"
  shutil.copytree(ckpt.directory, d)
  last = info["chunks"]
  torn = d / f"{last + 1}.orbax-checkpoint-tmp"
  shutil.copytree(d / str(last), torn)
  for f in (torn / "state").rglob("*"):
    if f.is_file():
      f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
  c = checkpoint.Checkpoints(d)
  assert c.latest() == last
  got, _ = c.restore(experiment.setup(CFG, WHO)[1])
  assert int(np.asarray(got.trial).sum()) > 0


def corrupt(d: pathlib.Path, how: str):
  step = max(int(p.name) for p in d.iterdir() if p.name.isdigit())
  if how == "truncated":
    for f in (d / str(step) / "state").rglob("*"):
      if f.is_file() and f.stat().st_size > 64:
        f.write_bytes(f.read_bytes()[:16])
  elif how == "format":
    meta = d / str(step) / "meta" / "metadata"
    m = json.loads(meta.read_text())
    meta.write_text(json.dumps({**m, "format": 99}))
  elif how == "version":
    meta = d / str(step) / "meta" / "metadata"
    m = json.loads(meta.read_text())
    meta.write_text(json.dumps({**m, "versions": {**m["versions"], "mujoco": "0.0.1"}}))
  elif how == "meta":
    (d / str(step) / "meta" / "metadata").write_text("{not json")


@pytest.mark.parametrize("how, needle", [("truncated", "corrupt"), ("format", "format 99"),
                                         ("version", "other versions: mujoco 0.0.1"), ("meta", "corrupt")])
def test_damaged_checkpoint_refused(uninterrupted, tmp_path, how, needle):
  d = tmp_path / "checkpoints"
  shutil.copytree(uninterrupted[2].directory, d)
  corrupt(d, how)
  with pytest.raises(checkpoint.CheckpointError, match=needle):
    checkpoint.Checkpoints(d).restore(experiment.setup(CFG, WHO)[1])


def test_missing_folder_refused(tmp_path):
  with pytest.raises(checkpoint.CheckpointError, match="no checkpoint folder"):
    replay.load(tmp_path / "nowhere")
  with pytest.raises(checkpoint.CheckpointError, match="no checkpoint in"):
    checkpoint.Checkpoints(tmp_path / "empty").latest()


# --- evaluation of saved learners ---------------------------------------------------------------


def test_replay_is_the_training_loops_greedy_walk(uninterrupted):
  """eval walks the saved CMACs as the training loop walks them with learning switched off:
  the same time walked by every learner. (Reaching the target does not promise a replay of it:
  the updates within that trial change the greedy policy after it.)"""
  ln, _, ckpt = uninterrupted
  saved = replay.load(ckpt.directory)
  assert saved.step == ckpt.latest() and saved.who == WHO and saved.cfg == CFG
  assert all(ln.trials_to_target > 0), "the fixture run should reach its 3-s target"
  everyone = list(range(len(WHO)))
  recs, _ = replay.evaluate(saved, everyone, replay.instances(saved, everyone, [{}]), CFG.target_s)
  # One trial of the training loop from the standing start with the saved agents, no updates.
  env, fresh, dt = experiment.setup(CFG, WHO)
  frozen = fresh._replace(agent=jax.tree.map(jnp.asarray, saved.agents))
  with pytest.MonkeyPatch.context() as mp:
    mp.setattr(agent, "learn", lambda spec, state, *_: (state, jnp.float32(0.0)))
    # batch_fns' cache bypassed: the patched program must not serve other tests.
    _, advance = learn.batch_fns.__wrapped__(dataclasses.replace(CFG, max_trials=1),
                                             int(round(CFG.target_s / dt)), donate=False)
    walked = np.asarray(advance(env, frozen).curve[:, 0])
  np.testing.assert_allclose([r["walked_s"] for r in recs], walked, rtol=0, atol=1e-6)
  assert any(not r["fell"] for r in recs), "no saved policy walks: the comparison says little"


@pytest.mark.parametrize("items, needle", [
    (["mass_scale"], "expected NAME=VALUES"), (["mass=0.8:1.2:3"], "unknown quantity 'mass'"),
    (["mass_scale=0.8:1.2"], "range is LO:HI:N"), (["mass_scale=1.2:0.8:3"], "range reversed"),
    (["mass_scale=0.1:1.2:3"], "outside"), (["mass_scale=1", "mass_scale=1.1"], "given twice"),
    (["length_scale=a,b"], "cannot read")])
def test_grid_parser_refuses(items, needle):
  with pytest.raises(ValueError, match=needle):
    replay.parse_grid(items)


def test_grid_parser():
  g = replay.parse_grid(["mass_scale=0.7:1.3:3", "length-scale=0.9,1.1"])
  assert g == dict(mass_scale=[0.7, 1.0, 1.3], length_scale=[0.9, 1.1])


def test_eval_checkpoint_grid(uninterrupted, tmp_path):
  out = tmp_path / "robust"
  eval_cli.main(["--checkpoint", str(uninterrupted[2].directory), "--learners", "0,3", "--duration", "1",
                 "--grid", "mass_scale=0.9,1.1", "length_scale=0.95,1.05", "--out", str(out)])
  recs = json.loads((out / "metrics.json").read_text())
  assert len(recs) == 2 * 4 and {r["learner"] for r in recs} == {0, 3}
  table = (out / "robustness.csv").read_text().splitlines()
  assert len(table) == 1 + 4 and table[0].startswith("robot,mass_scale,length_scale,learners,walking_fraction")
  for name in ("robustness_walking_spring_flamingo.png", "robustness_speed_spring_flamingo.png",
               "stick_diagram.png", "time_series.png", "metrics.csv"):
    assert (out / name).stat().st_size > 0


@pytest.mark.parametrize("extra, needle", [
    (["--learners", "9"], "outside the checkpoint's learners"), (["--grid", "mass=1"], "unknown quantity"),
    (["--swing-time", "0.4"], "the task is the run's"), (["--step", "12345"], "no checkpoint step 12345"),
    (["--grid", "mass_scale=1", "--mass-scale", "1"], "both given"),
    (["--policy", "heuristic"], "the policies are the saved learners'"), (["--timestep", "-1"], "timestep"),
    (["--video-seconds", "3"], "applies only with --video")])
def test_eval_checkpoint_bad_input(uninterrupted, tmp_path, capsys, extra, needle):
  argv = ["--checkpoint", str(uninterrupted[2].directory), "--out", str(tmp_path / "e"), *extra]
  with pytest.raises(SystemExit) as e:
    eval_cli.main(argv)
  assert needle in str(e.value) and e.value.code != 0


def test_eval_missing_checkpoint(tmp_path):
  with pytest.raises(SystemExit, match="no checkpoint folder"):
    eval_cli.main(["--checkpoint", str(tmp_path / "none"), "--out", str(tmp_path / "e")])


# --- train.py: resume after kill -9, refusals -----------------------------------------------------

ARGV = ["--num-seeds", "1", "--max-trials", "5", "--chunk-seconds", "1", "--checkpoint-every", "1", "--frozen-walk", "off",
        "--robot", "spring_flamingo", "--ankle-control", "on,off"]


def train_cmd(out, *extra):
  return [sys.executable, str(REPO / "train.py"), *ARGV, "--out", str(out), *extra]


def test_kill_and_resume_gives_the_same_summary(tmp_path):
  # The three processes share the test run's persistent compilation cache (conftest.py): the
  # program compiles once, not thrice.
  env = {**os.environ, "JAX_PLATFORMS": "cpu"}
  subprocess.run(train_cmd(tmp_path / "full"), check=True, env=env, capture_output=True, cwd=REPO)
  full = json.loads((tmp_path / "full" / "summary.json").read_text())
  p = subprocess.Popen(train_cmd(tmp_path / "cut"), env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
  ckpts = tmp_path / "cut" / "checkpoints"
  while p.poll() is None and not (ckpts / "2").exists():
    time.sleep(0.05)
  time.sleep(random.uniform(0.0, 0.3))
  p.send_signal(signal.SIGKILL)
  p.wait()
  assert not (tmp_path / "cut" / "summary.json").exists(), "killed too late: the run had finished"
  r = subprocess.run([sys.executable, str(REPO / "train.py"), "--out", str(tmp_path / "cut"), "--resume"],
                     env=env, capture_output=True, text=True, cwd=REPO)
  assert r.returncode == 0, r.stderr[-2000:]
  assert "resumed from checkpoint step" in r.stdout
  assert json.loads((tmp_path / "cut" / "summary.json").read_text()) == full


@pytest.fixture
def no_compile(monkeypatch):
  def refuse(*a, **k):
    raise AssertionError("should have been refused before running")
  monkeypatch.setattr(experiment, "run", refuse)


def test_train_refuses_existing_out_and_bad_resume(tmp_path, no_compile):
  out = tmp_path / "run"
  out.mkdir()
  (out / "config.json").write_text(json.dumps(dict(options=dict(max_trials=5))))
  with pytest.raises(SystemExit, match="--resume to continue it, --overwrite"):
    train.main([*ARGV, "--out", str(out)])
  with pytest.raises(SystemExit, match="no run to resume"):
    train.main(["--out", str(tmp_path / "other"), "--resume"])
  with pytest.raises(SystemExit, match="exclude each other"):
    train.main(["--out", str(tmp_path / "x"), "--resume", "--overwrite"])


def test_resume_refuses_changed_options(uninterrupted, tmp_path, no_compile):
  out = tmp_path / "run"
  out.mkdir()
  saved = dict(preset="default", implementation="s1", num_seeds=1, max_trials=5, robot="spring_flamingo")
  (out / "config.json").write_text(json.dumps(dict(options=saved)))
  with pytest.raises(SystemExit, match="--max-trials there is 5, not 7"):
    train.main(["--out", str(out), "--resume", "--max-trials", "7"])
