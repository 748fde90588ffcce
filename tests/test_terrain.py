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
  # a flat ground (a batch with steps puts every instance on the boxes), and steps up to 2 cm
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
  heights, flat = map(np.asarray, env.perturb.ground)
  assert heights.shape == (2, terrain.PLANKS) and flat.tolist() == [False, True]
  np.testing.assert_allclose(heights[0], a, atol=1e-7)
  assert not heights[1].any()  # the other instance walks a flat ground
  m = robots.build_model(robots.get_robot("spring_flamingo", 1.0, 1.0), ground=True)
  assert [m.body(int(b)).name for b in np.flatnonzero(m.body_mocapid >= 0)] == [f"ground_{s}" for s in range(terrain.WINDOW + 1)]
  # The boxes around a hip anywhere on the ground: the planks in play and the floor box cover
  # 0.6 m behind to 0.8 m ahead of it without a gap, each top the ground's height there.
  for heights in (a, np.zeros_like(a)):
    for hip in (0.0, 0.55, 0.93, 7.31, 100.0):
      box = terrain.window(heights, not heights.any(), hip)
      half = np.r_[np.full(terrain.WINDOW, terrain.PLANK / 2), terrain.FLOOR_HALF] + terrain.OVERLAP
      play = box[:, 2] > terrain.AWAY / 2
      spans = sorted(span for span in zip(box[play, 0] - half[play], box[play, 0] + half[play], box[play, 2])
                     if span[1] > hip - 1 and span[0] < hip + 1)  # the floor box stays at the start
      assert spans[0][0] <= hip - 0.6 + 1e-9 and spans[-1][1] >= hip + 0.8 - 1e-9, (hip, spans)
      for (_, b, _), (c, _, _) in zip(spans, spans[1:]):
        assert abs(b - c - 2 * terrain.OVERLAP) < 1e-9, (hip, spans)  # each reaching into the next
      mid = np.asarray([(lo + hi) / 2 for lo, hi, _ in spans])
      np.testing.assert_allclose([z + terrain.THICKNESS / 2 for *_, z in spans], terrain.height_at(heights, mid))
      if not heights.any():
        assert play.sum() == 1  # a flat ground is the floor box alone, under the hip


def test_a_sphere_pressed_beside_a_step_is_pushed_up():
  """A foot sphere sunk into a plank beside the riser of a higher one, its centre 4 mm below the
  top and 3 mm from the riser (an impact sinks M2's toe sphere 11 mm there): the lower plank's
  contact pushes it up. Were the boxes to abut, the lower box's nearest face would be its end
  under the riser, and both boxes would push sideways, pinching the sphere in the joint (M2's
  toe, held there by friction through its swing, pulled the robot past V_u on 5 mm steps)."""
  spec = robots.scene_spec("step", None, ground=True)
  ball = spec.worldbody.add_body(name="ball", mass=0.1, inertia=[1e-5] * 3)
  ball.add_freejoint()
  ball.add_geom(type=robots.mujoco.mjtGeom.mjGEOM_SPHERE, size=[robots.CONTACT_RADIUS, 0, 0])
  m = spec.compile()
  d = robots.mujoco.MjData(m)
  heights = np.zeros(terrain.PLANKS)
  j = int(round((terrain.FLAT - terrain.X0) / terrain.PLANK)) + 2  # a plank in play
  heights[j + 1] = 0.005
  riser = terrain.X0 + (j + 1) * terrain.PLANK
  d.mocap_pos[:] = terrain.window(heights, False, riser)
  d.qpos[:3] = riser - 0.003, 0.0, -0.004
  robots.mujoco.mj_forward(m, d)
  lower = m.body("ground_%d" % (j % terrain.WINDOW)).id
  normals = [d.contact[i].frame[:3] for i in range(d.ncon) if lower in (m.geom_bodyid[d.contact[i].geom1],
                                                                         m.geom_bodyid[d.contact[i].geom2])]
  assert len(normals) == 1 and abs(normals[0][2]) > 0.99, normals


def test_a_flat_ground_is_the_floor(walks):
  """A flat ground (h = 0) walks as the floor plane: C MuJoCo to round-off over the whole walk,
  MJX within the engines' difference on the floor (float32 against float64 from one start:
  6.1 mm on the hip over this first second, on the floor as on the floor box)."""
  _, (_, m), (_, c, _, _), (_, plane, _, _) = walks
  assert c.qpos.shape[1:] == plane.qpos.shape[1:]  # both walk all 3 s
  assert np.abs(c.qpos[0] - plane.qpos[0]).max() < 1e-9
  k = int(1.0 / (0.002 * EVERY))  # the first second, on the flat stretch for both instances
  assert np.abs(np.asarray(m.qpos[0, :k], np.float64) - c.qpos[0, :k])[:, :2].max() < 8e-3


def test_feet_land_on_the_planks_in_both_engines(walks):
  """On steps up to 2 cm the feet's heel and toe spheres rest on plank tops in both engines,
  which begin to differ only once the steps start (the walks are chaotic there, as on the floor)."""
  insts, (recs, m), (met, c, _, _), _ = walks
  heights = terrain.profile(HEIGHT, 3)
  geom = walk.build_batch(insts[1:])[0].geom
  for name, rec in (("mjx", m), ("c", c)):
    q = np.asarray(rec.qpos[1], np.float64)
    legs = jax.vmap(lambda qq: kin.legs(jax.tree.map(lambda g: g[0], geom), qq))(q)
    tops = []
    for leg in legs:
      x, z = (np.stack([np.asarray(leg.heel[:, i]), np.asarray(leg.toe[:, i])]) for i in (0, 1))
      under = np.asarray(terrain.height_at(heights, x))
      resting = (x > terrain.FLAT + 0.05) & (np.abs(z - under - robots.CONTACT_RADIUS) < 2e-3)
      assert resting.any(), name  # each foot has stood on a plank
      tops.append(under[resting])
    assert np.unique(np.round(np.concatenate(tops), 5)).size >= 3, name  # on planks of several heights
  assert recs[1]["steps"] >= 4 and met["steps"][1] >= 4
