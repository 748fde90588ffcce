"""The batch-shrinking rules (`shrinking.Shrinker`), on the host: which batch the learners
still running move to, where, and what a checkpoint records to take the same batch again."""

import jax
import numpy as np
import pytest
from jax.sharding import Mesh

from mjxbiped import shrinking


def mesh(n=1):
  return Mesh(np.asarray(jax.devices()[:1] * n), ("learners",))


def test_pow2():
  assert [shrinking.pow2(n) for n in (1, 2, 3, 4, 5, 17)] == [1, 2, 4, 4, 8, 32]


def test_main_mesh_quarters():
  """Shrinks only to a quarter of the batch or less, not below min_batch."""
  s = shrinking.Shrinker(mesh(), min_batch=16)
  assert s.target(900, 1024) is None  # 1024 would not shrink
  assert s.target(256, 1024) == (256, "main")
  assert s.target(257, 1024) is None  # 512 > 1024 / 4
  assert s.target(3, 64) == (16, "main")  # the floor
  assert s.target(3, 16) is None


def test_tail_takes_what_fits():
  """With a tail of 16 devices, 4 per device: the batch moves as soon as 64 or fewer run,
  whatever the quarter rule says, then quarters on: to one learner per device, then over
  fewer devices, down to the last learner on one."""
  tail = Mesh(np.asarray(jax.devices()[:1] * 16), ("learners",))
  s = shrinking.Shrinker(mesh(), min_batch=4096, tail=tail, tail_per_device=4)
  assert s.target(65, 1024) is None
  assert s.target(64, 1024) == (64, "tail")
  assert s.target(40, 1024) == (64, "tail")
  assert s.target(17, 1024) == (32, "tail")
  s.take(np.arange(40), 64, "tail", chunk=7)
  assert s.where == "tail" and s.real == 40 and len(s.rows) == 64 and (s.rows[40:] == 39).all()
  assert s.target(17, 64) is None  # 32 > 64 / 4
  assert s.target(16, 64) == (16, "tail")
  s.take(np.arange(16), 16, "tail", chunk=8)
  assert s.current_mesh.size == 16
  assert s.target(5, 16) is None  # 8 > 16 / 4
  assert s.target(4, 16) == (4, "tail")
  s.take(np.arange(3), 4, "tail", chunk=9)
  assert s.current_mesh.size == 4 and s.current_mesh.devices.tolist() == tail.devices[:4].tolist()
  assert s.target(2, 4) is None and s.target(1, 4) == (1, "tail")
  assert s.sizes_ahead(1024) == [64, 16, 4, 1]
  assert s.sizes_ahead(20) == [32, 8, 2]
  assert shrinking.Shrinker(mesh(), 16).sizes_ahead(1024) == []


def test_merged_and_held_round_trip():
  s = shrinking.Shrinker(mesh(), min_batch=1)
  full = dict(a=np.arange(8.0), b=np.zeros((8, 2)))
  assert s.merged(full, "running") == "running"  # unshrunk: the running batch is the whole
  s.take(np.array([2, 5]), 4, "main", chunk=3)
  running = dict(a=np.array([20.0, 50.0, 50.0, 50.0]), b=np.ones((4, 2)))
  m = s.merged(full, running)
  assert m["a"].tolist() == [0, 1, 20, 3, 4, 50, 6, 7] and m["b"][[2, 5]].all() and not m["b"][[0, 1, 3]].any()
  assert full["a"][2] == 2  # the whole batch as taken is not changed
  again = shrinking.Shrinker(mesh(), min_batch=1)
  again.resume(s.held(), chunk=9)
  assert (again.rows == s.rows).all() and again.real == 2 and again.where == "main"
  assert again.history == [[9, 4, 2, "main"]]


def test_tail_checkpoint_needs_a_tail():
  s = shrinking.Shrinker(mesh(), 16, tail=mesh(2), tail_per_device=2)
  s.take(np.array([1]), 2, "tail", chunk=1)
  with pytest.raises(ValueError, match="tail"):
    shrinking.Shrinker(mesh(), 16).resume(s.held(), chunk=1)


def test_bad_settings_refused():
  with pytest.raises(ValueError, match="min_batch"):
    shrinking.Shrinker(mesh(), 0)
  with pytest.raises(ValueError, match="tail_per_device"):
    shrinking.Shrinker(mesh(), 1, tail=mesh(), tail_per_device=0)
