"""Checkpoints of a learner batch with orbax: step-numbered folders, atomic, the last few kept.

A checkpoint holds every leaf of the batch pytree (PRNG keys as their raw data) plus JSON
metadata: the format number, the leaf paths, the versions and a fingerprint of the run (its
config, learners and chunk length). Restoring needs a batch of the same structure (`like`,
e.g. a freshly initialised one, whose shardings are reused) and refuses a checkpoint whose
format, fingerprint or leaves differ, naming what differs. Orbax writes each step into a
temporary folder and renames it when complete, so a kill during a save leaves the previous
step as the latest.
"""

from __future__ import annotations

import json
import pathlib
from importlib import metadata

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp
from absl import logging

logging.set_verbosity(logging.ERROR)  # orbax's info/warnings about read-only folders are noise here

FORMAT = 1
VERSIONED = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "orbax-checkpoint")


class CheckpointError(Exception):
  """A missing, unreadable or mismatched checkpoint (a user-facing message)."""


def versions() -> dict[str, str]:
  return {p: metadata.version(p) for p in VERSIONED}


def _is_key(x) -> bool:
  return jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _flat(tree):
  """{index: array} with keys as raw data (empty leaves left out: orbax cannot store them,
  and `like` supplies them), and every leaf's path."""
  leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
  arrays = {f"{i:04d}": jax.random.key_data(x) if _is_key(x) else x for i, (_, x) in enumerate(leaves) if x.size}
  return arrays, [jax.tree_util.keystr(p) for p, _ in leaves]


def _normal(obj):
  return json.loads(json.dumps(obj, default=str))


class Checkpoints:
  """The step folders under `directory` (a run's DIR/checkpoints)."""

  def __init__(self, directory, keep: int = 3, read_only: bool = False):
    self.directory = pathlib.Path(directory).absolute()
    if read_only and not self.directory.is_dir():
      raise CheckpointError(f"no checkpoint folder {self.directory}")
    opts = ocp.CheckpointManagerOptions(max_to_keep=keep, create=not read_only, read_only=read_only,
                                        enable_async_checkpointing=False)
    self._mgr = ocp.CheckpointManager(self.directory, options=opts)

  def steps(self) -> list[int]:
    self._mgr.reload()
    return list(self._mgr.all_steps())

  def latest(self) -> int:
    steps = self.steps()
    if not steps:
      raise CheckpointError(f"no checkpoint in {self.directory}")
    return max(steps)

  def save(self, step: int, tree, run: dict, extra: dict | None = None):
    """Saves `tree` as `step` with the run's fingerprint `run` and `extra` metadata (JSON)."""
    arrays, paths = _flat(tree)
    meta = dict(format=FORMAT, step=step, paths=paths, run=_normal(run), versions=versions(),
                extra=_normal(extra or {}))
    self._mgr.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(arrays), meta=ocp.args.JsonSave(meta)),
                   force=True)
    self._mgr.wait_until_finished()

  def meta(self, step: int | None = None) -> dict:
    step = self.latest() if step is None else step
    if step not in self.steps():
      raise CheckpointError(f"no checkpoint step {step} in {self.directory}; steps there: {self.steps()}")
    try:
      meta = self._mgr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta
    except Exception as e:  # noqa: BLE001 - orbax raises many kinds for a damaged folder
      raise CheckpointError(f"{self.directory / str(step)}: metadata unreadable (corrupt or truncated): "
                            f"{type(e).__name__}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
      found = meta.get("format") if isinstance(meta, dict) else None
      raise CheckpointError(f"{self.directory / str(step)}: checkpoint format {found!r}, this version reads {FORMAT}")
    return meta

  def restore(self, like, run: dict | None = None, step: int | None = None):
    """(tree shaped like `like`, metadata) of `step` (default: the latest). Refuses a
    checkpoint of another run (`run` differs from the saved fingerprint), of other versions or
    of another structure of state."""
    step = self.latest() if step is None else step
    meta = self.meta(step)
    where = self.directory / str(step)
    if run is not None:
      saved, given = meta["run"], _normal(run)
      for k in sorted(set(saved) | set(given)):
        if saved.get(k) != given.get(k):
          raise CheckpointError(f"{where} belongs to another run: '{k}' differs from this run's config")
    if meta["versions"] != versions():
      diff = [f"{p} {meta['versions'].get(p)} (now {v})" for p, v in versions().items() if meta["versions"].get(p) != v]
      raise CheckpointError(f"{where} was written with other versions: {', '.join(diff)}")
    paths = _flat(like)[1]
    if meta["paths"] != paths:
      raise CheckpointError(f"{where} holds another structure of state ({len(meta['paths'])} leaves, expected "
                            f"{len(paths)}): written by an incompatible version")
    return self._read(step, meta, "", like), meta

  def restore_part(self, prefix: str, like, step: int | None = None):
    """The part of the saved state at path `prefix` (e.g. ".agent"), shaped like `like`, of
    `step` (default: the latest), and the metadata. Read by path, so the rest of the state may
    have another structure (e.g. written before a learner field was added): evaluation needs
    only this part."""
    step = self.latest() if step is None else step
    meta = self.meta(step)
    return self._read(step, meta, prefix, like), meta

  def _read(self, step: int, meta: dict, prefix: str, like):
    """The leaves of `like` read by their paths under `prefix` from `step` (whose metadata is
    `meta`), onto `like`'s shardings; keys wrapped as `like`'s, empty leaves taken from `like`."""
    where = self.directory / str(step)
    leaves = jax.tree_util.tree_flatten_with_path(like)[0]
    saved_at = {p: f"{i:04d}" for i, p in enumerate(meta["paths"])}
    wanted = [prefix + jax.tree_util.keystr(p) for p, _ in leaves]
    missing = [w for w in wanted if w not in saved_at]
    if missing:
      raise CheckpointError(f"{where} holds no {', '.join(missing)}: written by an incompatible version")
    data = {saved_at[w]: jax.random.key_data(x) if _is_key(x) else x for w, (_, x) in zip(wanted, leaves) if x.size}
    try:
      saved = ocp.StandardCheckpointHandler().metadata(where / "state")
    except Exception as e:  # noqa: BLE001
      raise CheckpointError(f"{where}: state unreadable (corrupt or truncated): {type(e).__name__}") from None
    for w, (_, x) in zip(wanted, leaves):
      k = saved_at[w]
      if x.size and (k not in saved or tuple(saved[k].shape) != data[k].shape):
        raise CheckpointError(f"{where}: {w} has shape {saved[k].shape if k in saved else None}, expected {x.shape}")
    # Orbax restores every saved array: the rest go to the CPU.
    cpu = jax.sharding.SingleDeviceSharding(jax.devices("cpu")[0])
    abstract = {k: jax.ShapeDtypeStruct(m.shape, m.dtype, sharding=cpu) for k, m in saved.items()}
    abstract.update({k: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding) for k, x in data.items()})
    try:
      got = self._mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract))).state
    except Exception as e:  # noqa: BLE001
      raise CheckpointError(f"{where}: state unreadable (corrupt or truncated): {type(e).__name__}") from None

    def leaf(w, x):
      if not x.size:
        return x
      v = got[saved_at[w]]
      return jax.random.wrap_key_data(v, impl=jax.random.key_impl(x)) if _is_key(x) else v
    return jax.tree.unflatten(jax.tree.structure(like), [leaf(w, x) for w, (_, x) in zip(wanted, leaves)])
