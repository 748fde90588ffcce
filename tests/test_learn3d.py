"""Learning on M2 in 3D: the sagittal learner with the frontal formula, and both planes learned
(a second CMAC Q-learner correcting the frontal formula's lateral placement), end to end on a short target; a saved run
replays with both learners; the frontal learner is refused on a planar robot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxbiped import checkpoint, experiment, learn, replay, walk

TARGET_S = 3.0
WHO = experiment.Learners((walk.Instance(robot="m2_3d"),), cond=(0, 0), seeds=(0, 1))


@pytest.fixture(scope="module")
def both_learned(tmp_path_factory):
  cfg = learn.Config(implementation="s1", max_trials=6, target_s=TARGET_S, frontal="learned")
  ckpt = checkpoint.Checkpoints(tmp_path_factory.mktemp("frontal") / "checkpoints")
  ln, info = experiment.run(cfg, WHO, chunk_s=2.0, checkpoints=ckpt)
  return cfg, ln, info, ckpt.directory


def test_both_learners_learn_from_the_trials(both_learned):
  cfg, ln, info, _ = both_learned
  assert info["done"] == 2
  trials = np.sum(~np.isnan(ln.curve), axis=1)
  assert (trials >= 2).all()  # failures happened and were learned from, in both planes
  assert np.abs(ln.agent.weights).max() > 0 and np.abs(ln.frontal.weights).max() > 0
  # Each learner's frontal tilings are its own (drawn from its seed).
  assert not np.array_equal(ln.frontal.offsets[0], ln.frontal.offsets[1])
  # Failures lower Q: the frontal learner's weights only ever move toward R_f < 0 or γ max Q ≤ 0.
  assert ln.frontal.weights.max() <= 1e-6


def test_saved_run_replays_both_planes(both_learned):
  """replay.load restores both CMACs; the greedy policy's frontal choice is one of the actions,
  and walking it reproduces the run's own frozen walk of the final policy (learning off)."""
  cfg, ln, _, directory = both_learned
  saved = replay.load(directory)
  sag, front = saved.agents
  np.testing.assert_array_equal(sag.weights, ln.agent.weights)
  np.testing.assert_array_equal(front.weights, ln.frontal.weights)
  walked = replay.frozen(cfg, WHO, saved.agents).walked_s
  again = replay.frozen(cfg, WHO, learn.policy_state(cfg, ln)).walked_s
  np.testing.assert_array_equal(walked, again)
  assert (walked > 0).all()


def test_bad_frontal_settings_refused():
  with pytest.raises(ValueError, match="frontal"):
    learn.Config(frontal="sideways").validate()
  with pytest.raises(ValueError, match="not built for s3_speed"):
    learn.Config(implementation="s3_speed", frontal="learned",
                 cmac=learn.CmacLayout(width=(0.25, 0.05, 1.0, 0.4))).validate()
  with pytest.raises(ValueError, match="frontal_actions: the corrections must be"):
    learn.Config(frontal="learned", frontal_actions=(0.02, 0.01)).validate()


def test_a_frontal_run_saved_before_its_corrections_were_recorded_reads_as_their_set():
  """Runs saved with the ±6 cm corrections (13, 1 cm apart) before the set was a field keep it."""
  d = learn.Config(frontal="learned").record()
  assert learn.Config.from_dict(d).frontal_actions == learn.FRONTAL.actions == tuple(np.round(np.arange(-3, 4) * 0.01, 6))
  del d["frontal_actions"]
  assert learn.Config.from_dict(d).frontal_actions == tuple(np.round(np.arange(-6, 7) * 0.01, 6))
