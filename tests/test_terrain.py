"""Uneven ground: a row of planks whose heights each walk draws, the same in MJX and C MuJoCo,
that the feet land on and the controller's contact test reads (one MJX compile)."""

import jax
import numpy as np
import pytest

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import policies, reference, robots, rollout, terrain, walk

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
  flat = int(round((terrain.FLAT - terrain.X0) / terrain.PLANK))
  assert not a[:flat].any() and 0 <= a.min() and a.max() <= 0.02 and a[flat:].std() > 0.004
  np.testing.assert_allclose(b, a * 2.5)  # one shape per seed, scaled by the height
  assert not np.allclose(a, terrain.profile(0.02, 8))
  env, _ = walk.build_batch([walk.Instance(ground_height=0.02, ground_seed=7), walk.Instance(slope=1.0)])
  assert env.perturb.ground.shape == (2, terrain.PLANKS)
  np.testing.assert_allclose(np.asarray(env.perturb.ground[0]), a, atol=1e-7)
  assert not np.asarray(env.perturb.ground[1]).any()  # the other instance walks flat planks
  m = robots.build_model(robots.get_robot("spring_flamingo", 1.0, 1.0), ground=True)
  assert [m.body(int(b)).name for b in np.flatnonzero(m.body_mocapid >= 0)] == [f"ground_{s}" for s in range(terrain.WINDOW)]
  # The boxes around a hip anywhere on the ground: gap-free, each top the plank height under it.
  for hip in (0.0, 0.55, 7.31, 100.0):
    box = terrain.window(a, hip)
    order = np.argsort(box[:, 0])
    np.testing.assert_allclose(np.diff(box[order, 0]), terrain.PLANK)
    assert box[:, 0].min() - terrain.PLANK / 2 <= hip - 0.6 + 1e-9 and box[:, 0].max() + terrain.PLANK / 2 >= hip + 0.8 - 1e-9
    np.testing.assert_allclose(box[:, 2] + terrain.THICKNESS / 2, terrain.height_at(a, box[:, 0]))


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
