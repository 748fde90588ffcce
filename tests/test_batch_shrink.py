"""The batch shrinks to the learners still running (experiment.run's `min_batch`): fewer
physics steps are paid for, the learners run the trials they run in the whole batch (on one
device and on four), and a run cut off while shrunk resumes from its checkpoint to the same
results, bit for bit."""

import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

from mjxbiped import checkpoint, experiment, learn, walk

# Random offsets: WHO's seeds were picked under them (below).
CFG = learn.Config(implementation="s1", max_trials=10, target_s=3.0, offsets="random")
# Seeds picked from their run times (sum of trial lengths, 1-s chunks): 11 learners are done
# by chunk 10, two limp ones during chunk 12, the last three during chunks 15, 16 and 17. So
# the batch of 16 shrinks to 4 for the 3 still running (one row of padding) after chunk 12,
# then to 1 after chunk 16; on 4 devices only the first shrink happens.
WHO = experiment.Learners((walk.Instance(), walk.Instance(ankle_control=False)), cond=(0,) * 13 + (1,) * 3,
                          seeds=(0, 1, 2, 3, 4, 6, 9, 10, 11, 12, 13, 7, 15) + (3, 4, 6))
CHUNK_S = 1.0
RESULTS = ("agent", "trial", "done", "trials_to_target", "curve", "last", "log", "log_n")


def results(ln):
  """What a learner learns and records (a done learner's simulation and key walk on, unused)."""
  key = lambda x: jax.random.key_data(x) if jax.numpy.issubdtype(x.dtype, jax.dtypes.prng_key) else x
  return {name: [np.asarray(key(x)) for x in jax.tree.leaves(getattr(ln, name))] for name in RESULTS}


def assert_same(a, b):
  ra, rb = results(a), results(b)
  for name in RESULTS:
    for x, y in zip(ra[name], rb[name]):
      np.testing.assert_array_equal(x, y, err_msg=name)


def assert_close(a, b):
  """Counts equal, floats to rtol 1e-5: XLA on CPU computes at another batch size slightly
  differently (here up to 1.5e-8 in a weight)."""
  for name in a:
    for x, y in zip(a[name], b[name]):
      if np.issubdtype(x.dtype, np.floating) and name != "curve":
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7, err_msg=name)
      else:
        np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.fixture(scope="module")
def whole():
  return experiment.run(CFG, WHO, chunk_s=CHUNK_S, min_batch=len(WHO))


@pytest.fixture(scope="module")
def shrunk(tmp_path_factory):
  ckpt = checkpoint.Checkpoints(tmp_path_factory.mktemp("shrunk") / "checkpoints")
  return (*experiment.run(CFG, WHO, chunk_s=CHUNK_S, min_batch=1, checkpoints=ckpt, checkpoint_every=2), ckpt)


def test_whole_batch_never_shrinks(whole):
  ln, info = whole
  assert info["shrunk"] == [] and info["total_physics_steps"] == info["chunks"] * round(CHUNK_S / info["dt"]) * len(WHO)


def test_shrinking_keeps_what_learners_learn(whole, shrunk):
  """The shrunk run pays for fewer steps and its learners run the same trials, to the same
  lengths, and learn the same CMACs (floats to a tolerance: `assert_close`), with a row of
  padding (a copy of the last learner running) in the batch."""
  (full, info), (ln, info_s, _) = whole, shrunk
  # [chunk, batch, learners running]: the first shrink pads 3 to 4; the second starts from a
  # shrunk batch.
  assert info_s["shrunk"] == [[12, 4, 3], [16, 1, 1]], info_s["shrunk"]
  assert info_s["chunks"] == info["chunks"]
  assert info_s["total_physics_steps"] == (12 * 16 + 4 * 4 + 1 * 1) * round(CHUNK_S / info["dt"])
  assert ln.trial.shape == (len(WHO),)
  assert_close(results(ln), results(full))
  assert ln.done.all() and 0 < (ln.trials_to_target > 0).sum() < len(WHO)  # both ways of being done


class Interrupt(Exception):
  pass


def test_resume_of_a_shrunk_run(shrunk, tmp_path):
  """Checkpoints hold the whole batch: a run cut off while shrunk resumes to the same results."""
  ln_s, info_s, _ = shrunk
  at = info_s["shrunk"][0][0]
  saved = at + 1 + (at + 1) % 2  # the first checkpoint (every 2 chunks) taken while shrunk
  assert saved < info_s["chunks"], "the run ends too soon after shrinking to test a resume"
  ckpt = checkpoint.Checkpoints(tmp_path / "checkpoints")
  calls = []

  def crash(i):
    calls.append(i)
    if len(calls) == saved + 1:  # one chunk past that checkpoint
      raise Interrupt
  with pytest.raises(Interrupt):
    experiment.run(CFG, WHO, chunk_s=CHUNK_S, progress=crash, min_batch=1, checkpoints=ckpt, checkpoint_every=2)
  assert ckpt.latest() == saved
  ln, info = experiment.run(CFG, WHO, chunk_s=CHUNK_S, min_batch=1, checkpoints=ckpt, checkpoint_every=2,
                            resume=True)
  assert info["first_chunk"] == saved and info["chunks"] == info_s["chunks"]
  # It went on with the batch it was saved with (not one made afresh from the learners still
  # running then), and shrank where the uninterrupted run did.
  held = [e for e in info_s["shrunk"] if e[0] < saved][-1]
  assert info["shrunk"] == [[saved, *held[1:]]] + [e for e in info_s["shrunk"] if e[0] >= saved]
  assert_same(ln, ln_s)


def test_min_batch_refused():
  with pytest.raises(ValueError, match="min_batch"):
    experiment.run(CFG, WHO, min_batch=0)


# Runs in a fresh process: the device count is fixed when JAX starts its backend.
FOUR = r"""
import sys
import numpy as np
import test_batch_shrink as t
from mjxbiped import experiment
ln, info = experiment.run(t.CFG, t.WHO, chunk_s=t.CHUNK_S, min_batch=1, devices=4)
r = t.results(ln)
np.savez(sys.argv[1], shrunk=np.asarray(info["shrunk"]), devices=info["devices"],
         **{f"{n}.{i}": x for n in r for i, x in enumerate(r[n])})
"""


def test_shrinking_on_four_devices(whole, tmp_path):
  """Sharded over 4 (CPU) devices the batch shrinks to a multiple of 4: the 3 learners
  running after chunk 12 take one row per device, one of them padding."""
  env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
  here = pathlib.Path(__file__).parent
  r = subprocess.run([sys.executable, "-c", FOUR, str(tmp_path / "four.npz")], capture_output=True, text=True,
                     env={**env, "PYTHONPATH": os.pathsep.join([str(here), env.get("PYTHONPATH", "")])},
                     cwd=here.parent)
  assert r.returncode == 0, r.stderr[-3000:]
  four = np.load(tmp_path / "four.npz")
  assert int(four["devices"]) == 4 and four["shrunk"].tolist() == [[12, 4, 3]]
  full = results(whole[0])
  assert_close({n: [four[f"{n}.{i}"] for i in range(len(full[n]))] for n in full}, full)


# The tail on CPU devices: the main batch on one device, the last learners moved to two.
TAIL = r"""
import sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
import numpy as np
import test_batch_shrink as t
from mjxbiped import checkpoint, experiment
run = lambda ckpt, **kw: experiment.run(t.CFG, t.WHO, chunk_s=t.CHUNK_S, devices=1, min_batch=len(t.WHO),
                                        tail_devices=2, tail_per_device=2, checkpoints=ckpt, checkpoint_every=2, **kw)
ln, info = run(checkpoint.Checkpoints(sys.argv[2] + "/a"))
calls = []
def crash(i):
  calls.append(i)
  if len(calls) == 15:  # one chunk past the first checkpoint taken on the tail (chunk 14)
    raise KeyboardInterrupt
ckpt = checkpoint.Checkpoints(sys.argv[2] + "/b")
try:
  run(ckpt, progress=crash)
except KeyboardInterrupt:
  pass
saved = ckpt.latest()
again, info2 = run(ckpt, resume=True)
r, r2 = t.results(ln), t.results(again)
np.savez(sys.argv[1], moved=np.asarray([e[:3] for e in info["tail"]["moved"]]), saved=saved,
         first=info2["first_chunk"], moved2=np.asarray([e[:3] for e in info2["tail"]["moved"]]),
         tail_chunks=info["phases"]["tail"]["chunks"], chunks=info["chunks"], chunks2=info2["chunks"],
         **{f"{n}.{i}": x for n in r for i, x in enumerate(r[n])}, **{f"again.{n}.{i}": x for n in r2 for i, x in enumerate(r2[n])})
"""


def test_tail_on_cpu_devices(whole, tmp_path):
  """Once 3 learners run (after chunk 12) they fit 2 per device on the two tail devices
  (a batch of 4, one row padding), and the last (after chunk 16) runs alone on one: their
  trials as in the whole batch (floats to a tolerance), and a run killed on the tail resumes
  there, takes the same batches, and ends with the same results, bit for bit."""
  env = {**os.environ, "JAX_PLATFORMS": "cpu"}
  here = pathlib.Path(__file__).parent
  r = subprocess.run([sys.executable, "-c", TAIL, str(tmp_path / "tail.npz"), str(tmp_path)], capture_output=True,
                     text=True, env={**env, "PYTHONPATH": os.pathsep.join([str(here), env.get("PYTHONPATH", "")])},
                     cwd=here.parent)
  assert r.returncode == 0, r.stderr[-3000:]
  got = np.load(tmp_path / "tail.npz")
  assert got["moved"].tolist() == [[12, 4, 3], [16, 1, 1]] and int(got["tail_chunks"]) == int(got["chunks"]) - 12
  assert int(got["saved"]) == 14 and int(got["first"]) == 14 and got["moved2"].tolist() == [[14, 4, 3], [16, 1, 1]]
  assert int(got["chunks2"]) == int(got["chunks"])
  full = results(whole[0])
  assert_close({n: [got[f"{n}.{i}"] for i in range(len(full[n]))] for n in full}, full)
  for n in full:
    for i in range(len(full[n])):
      np.testing.assert_array_equal(got[f"again.{n}.{i}"], got[f"{n}.{i}"], err_msg=n)
