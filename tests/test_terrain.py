"""Uneven ground: a row of planks whose heights each walk draws, the same in MJX and C MuJoCo,
that the feet land on and the controller's contact test reads (one MJX compile)."""

import jax
import numpy as np
import pytest

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import policies, reference, rollout, terrain, walk

DURATION = 3.0
EVERY = 5
HEIGHT = 0.02


def c_walk(insts):
  (_, pp), _ = walk.heuristic_inputs(insts)
  return reference.walk_batch(ctl.FOOT_X, policies.lip_foot_placement, jax.device_get(pp), insts, rollout.S1_BOUNDS,
                              DURATION, record_every=EVERY)


@pytest.fixture(scope="module")
def walks():
  # flat planks (a batch with steps puts every instance on planks), and steps up to 2 cm
  insts = [walk.Instance(ground_height=0.0, push=1e-9), walk.Instance(ground_height=HEIGHT, ground_seed=3)]
  mjx = walk.run_heuristic(insts, DURATION, record_every=EVERY)
  plane = c_walk([walk.Instance(push=1e-9)])  # C MuJoCo on the floor plane
  return insts, mjx, c_walk(insts), plane


def test_a_ground_is_planks_of_drawn_heights():
  a, b = terrain.profile(0.02, 7), terrain.profile(0.05, 7)
  assert a[0] == 0 and 0 <= a.min() and a.max() <= 0.02 and a.std() > 0.004
  np.testing.assert_allclose(b, a * 2.5)  # one shape per seed, scaled by the height
  assert not np.allclose(a, terrain.profile(0.02, 8))
  env, _ = walk.build_batch([walk.Instance(ground_height=0.02, ground_seed=7), walk.Instance(slope=1.0)])
  assert env.perturb.ground.shape == (2, terrain.PLANKS + 1)
  np.testing.assert_allclose(np.asarray(env.perturb.ground[0]), a, atol=1e-7)
  assert not np.asarray(env.perturb.ground[1]).any()  # the other instance walks flat planks
  # under x: the flat stretch, then plank k from FLAT + k·PLANK
  x = np.asarray([0.0, terrain.FLAT - 0.01, terrain.FLAT + 0.01, terrain.FLAT + 3.5 * terrain.PLANK])
  np.testing.assert_allclose(np.asarray(terrain.height_at(a, x)), [0, 0, a[1], a[4]])


def test_flat_planks_are_the_floor(walks):
  """On flat planks each engine walks as on the floor plane: C MuJoCo to round-off until a foot
  first rests across a joint of two planks (two contacts where the floor has one; 2.7 s here),
  within a millimetre after; MJX within the engines' difference on the floor (float32 against
  float64 from one start: 6.1 mm on the hip over this first second, both on the floor and on
  flat planks)."""
  _, (_, m), (_, c, _, _), (_, plane, _, _) = walks
  t = np.asarray(c.time[0])
  assert np.abs(c.qpos[0] - plane.qpos[0])[t < 2.5].max() < 1e-9
  assert np.abs(c.qpos[0] - plane.qpos[0])[:, :2].max() < 1e-3
  k = int(1.0 / (0.002 * EVERY))  # the first second, on the flat stretch for both instances
  assert np.abs(np.asarray(m.qpos[0, :k], np.float64) - c.qpos[0, :k])[:, :2].max() < 8e-3


def test_feet_land_on_the_planks_in_both_engines(walks):
  """On steps up to 2 cm the stance foot stands on its plank's top in both engines, which
  begin to differ only once the steps start (the walks are chaotic there, as on the floor)."""
  insts, (recs, m), (met, c, _, _), _ = walks
  heights = terrain.profile(HEIGHT, 3)
  geom = walk.build_batch(insts[1:])[0].geom
  for name, rec in (("mjx", m), ("c", c)):
    q = np.asarray(rec.qpos[1], np.float64)
    legs = jax.vmap(lambda qq: kin.legs(jax.tree.map(lambda g: g[0], geom), qq))(q)
    ankle_x = np.stack([np.asarray(legs[0].ankle[:, 0]), np.asarray(legs[1].ankle[:, 0])])
    sole = np.stack([np.minimum(np.asarray(l.heel[:, 1]), np.asarray(l.toe[:, 1])) for l in legs])
    under = np.asarray(terrain.height_at(heights, ankle_x))
    on_plank = (ankle_x > terrain.FLAT + 0.05) & (np.abs(sole - under - 0.01) < 2e-3)
    assert on_plank.any(axis=1).all(), name  # each foot has stood on a plank
    assert np.unique(np.round(under[on_plank], 5)).size >= 3, name  # on planks of several heights
  assert recs[1]["steps"] >= 4 and met["steps"][1] >= 4
