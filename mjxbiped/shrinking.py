"""Batch shrinking: which learners of the whole batch the running batch holds, and where it runs.

A vmapped batch cannot drop the learners that are done (they walk on, frozen), so between
chunks the host takes the learners still running into a smaller batch once that quarters its
size: the power of two at or above their count, not below `min_batch`, padded to the mesh
with copies of the last. Each new size compiles once.

With a `tail` mesh (the host's CPU devices, while the batch runs on a GPU), the learners move
there as soon as they fit `tail_per_device` per device, and shrink on as the batch quarters:
first per device, then over fewer devices, one learner each, down to the last learner on one.
A GPU step costs about its kernel count times the launch latency whatever the batch, while
one CPU core steps a few learners in a fraction of that, and one learner fastest (a process
stepping many devices at once shares the host's cores and memory), so the few slowest
learners, which set a sweep's wall time, finish sooner there. Their programs compile in the
background as soon as the run starts.

The whole batch stays on the host (numpy) while shrunk; `merged` is the whole batch with the
running learners written back. Learners never interact, but XLA computes a learner's floats
differently in the last bits in another batch size or on another device, and a walker's chaos
can grow that into other trials: a shrunk run repeats itself bit for bit (checkpoints record
`held()`, so a resume takes the same batches), and equals an unshrunk run in distribution.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import time

import jax
import numpy as np
from jax.sharding import Mesh

from mjxbiped import sharding

MAIN, TAIL = "main", "tail"


def pow2(n: int) -> int:
  """The smallest power of two ≥ n (n ≥ 1)."""
  return 1 << (n - 1).bit_length()


def rows_of(tree, rows):
  """The learners `rows` of a batch: every `jax.Array` leaf's leading axis (numpy leaves of a
  model are static fields, shared by the batch)."""
  return jax.tree.map(lambda x: x[rows] if isinstance(x, jax.Array) else x, tree)


@dataclasses.dataclass
class Shrinker:
  """The running batch's place in the whole batch. `rows` None: the whole batch, unshrunk."""

  mesh: Mesh
  min_batch: int
  tail: Mesh | None = None
  tail_per_device: int = 1
  rows: np.ndarray | None = None  # learners of the whole batch held (the first `real` distinct)
  real: int = 0
  where: str = MAIN
  history: list = dataclasses.field(default_factory=list)  # [chunk, batch, learners running, where]

  def __post_init__(self):
    if self.min_batch < 1:
      raise ValueError(f"min_batch must be at least 1, got {self.min_batch}")
    if self.tail is not None and self.tail_per_device < 1:
      raise ValueError(f"tail_per_device must be at least 1, got {self.tail_per_device}")

  @property
  def current_mesh(self) -> Mesh:
    return self.tail_mesh(len(self.rows)) if self.where == TAIL else self.mesh

  def tail_mesh(self, size: int) -> Mesh:
    """The tail's first devices that a batch of `size` runs on (one learner each, or all)."""
    k = min(size, self.tail.size)
    return self.tail if k == self.tail.size else Mesh(self.tail.devices[:k], self.tail.axis_names)

  def _tail_size(self, n: int) -> int:
    d = self.tail.size
    return pow2(-(-n // d)) * d if n > d else min(pow2(n), d)

  def target(self, n_live: int, size: int) -> tuple[int, str] | None:
    """(batch size, where) to move `n_live` running learners to from a batch of `size`, or
    None to stay."""
    if self.tail is not None and (self.where == TAIL or n_live <= self.tail_per_device * self.tail.size):
      new = self._tail_size(n_live)
      return (new, TAIL) if self.where != TAIL or new <= size // 4 else None
    new = sharding.padded_size(max(self.min_batch, pow2(n_live)), self.mesh)
    return (new, MAIN) if new <= size // 4 else None

  def sizes_ahead(self, n: int) -> list[int]:
    """The tail batch sizes a batch of `n` learners may run in (largest first)."""
    if self.tail is None:
      return []
    top = self._tail_size(min(n, self.tail_per_device * self.tail.size))
    out = [top]
    while out[-1] >= 4:
      out.append(self._tail_size(out[-1] // 4))
    return out

  def take(self, live: np.ndarray, size: int, where: str, chunk: int):
    """Holds the learners `live` (indices of the whole batch) in a batch of `size` at `where`."""
    self.rows = np.concatenate([live, np.full(size - len(live), live[-1])])
    self.real, self.where = len(live), where
    self.history.append([chunk, size, len(live), where])

  def inputs(self, full_env):
    """The held rows of the whole batch's env (`rollout.Env`), on the current mesh."""
    return sharding.put(full_env if self.rows is None else rows_of(full_env, self.rows), self.current_mesh)

  def learners(self, full_host):
    """The held rows of the whole batch of learners (numpy, on the host), on the current mesh."""
    split = jax.sharding.NamedSharding(self.current_mesh, jax.sharding.PartitionSpec(sharding.AXIS))
    return jax.device_put(jax.tree.map(lambda x: x[self.rows], full_host), split)

  def merged(self, full_host, running):
    """The whole batch: `full_host` with the running batch's distinct learners written back
    (numpy; `running` itself while unshrunk)."""
    if self.rows is None:
      return running
    idx, real = self.rows[:self.real], self.real

    def one(a, b):
      a = np.array(a)  # a copy: the whole batch stays as taken
      a[idx] = b[:real]
      return a
    return jax.tree.map(one, full_host, jax.device_get(running))

  def held(self) -> dict:
    """What a checkpoint records beside the whole batch."""
    return dict(min_batch=self.min_batch, rows=None if self.rows is None else self.rows.tolist(), real=self.real,
                where=self.where, tail_devices=None if self.tail is None else self.tail.size,
                tail_per_device=self.tail_per_device)

  def resume(self, kept: dict, chunk: int):
    """Takes the batch a checkpoint's `held()` recorded."""
    if kept["rows"] is not None:
      where = kept["where"]
      if where == TAIL and self.tail is None:
        raise ValueError("the checkpoint was saved while the tail ran on CPU devices: resume with the same "
                         f"--tail-devices ({kept['tail_devices']})")
      self.rows, self.real, self.where = np.asarray(kept["rows"]), kept["real"], where
      self.history.append([chunk, len(self.rows), self.real, where])


class Compiler:
  """Calls the chunk program `fn(env, learners) -> learners`, compiled once per shape and
  placement, and compiles the batches a run will reach ahead, in a background thread, so
  that a move costs no compile on the critical path."""

  def __init__(self, fn):
    self.fn, self._pool, self._jobs = fn, concurrent.futures.ThreadPoolExecutor(1), {}
    self.seconds = 0.0  # compile time spent waiting on the critical path

  @staticmethod
  def _key(args):
    """Shape, type and placement of every array (or ShapeDtypeStruct) argument."""
    return tuple((x.shape, str(x.dtype), x.sharding) for x in jax.tree.leaves(args)
                 if isinstance(x, (jax.Array, jax.ShapeDtypeStruct)))

  def ahead(self, abstract_args):
    """Starts compiling for arguments shaped and placed like `abstract_args` (ShapeDtypeStructs)."""
    key = self._key(abstract_args)
    if key not in self._jobs:
      self._jobs[key] = self._pool.submit(lambda: self.fn.lower(*abstract_args).compile())

  def __call__(self, *args):
    if not hasattr(self.fn, "lower"):  # not a jitted function (e.g. wrapped by a test)
      return self.fn(*args)
    key = self._key(args)
    if key not in self._jobs:
      t = time.perf_counter()
      self._jobs[key] = concurrent.futures.Future()
      self._jobs[key].set_result(self.fn.lower(*args).compile())
      self.seconds += time.perf_counter() - t
    job = self._jobs[key]
    if not job.done():
      t = time.perf_counter()
      job.result()
      self.seconds += time.perf_counter() - t
    # The output (the learners) is the next call's last argument: give it back the argument's
    # shardings, which XLA may have written otherwise (e.g. replicated on one device), so the
    # next call finds the same program instead of compiling another.
    want = [x.sharding if isinstance(x, jax.Array) else None for x in jax.tree.leaves(args[-1])]
    out = job.result()(*args)
    leaves, tree = jax.tree.flatten(out)
    return jax.tree.unflatten(tree, [jax.device_put(x, w) if w is not None and x.sharding != w else x
                                     for x, w in zip(leaves, want)])

  def close(self):
    self._pool.shutdown(wait=False, cancel_futures=True)


def abstract(tree, size: int, mesh: Mesh):
  """`tree`'s array leaves as ShapeDtypeStructs of `size` learners split over `mesh`."""
  split = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(sharding.AXIS))
  return jax.tree.map(lambda x: jax.ShapeDtypeStruct((size,) + x.shape[1:], x.dtype, sharding=split)
                      if isinstance(x, jax.Array) else x, tree)
