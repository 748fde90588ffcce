"""The 3D biped's model and kinematics against C MuJoCo (float64): forward kinematics, link and
whole-body centres of mass, velocities, joint axes, the stance Jacobian and leg gravity."""

import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjxbiped import kinematics3d as k3
from mjxbiped import robots, robots3d

VARIANTS = [(1.0, 1.0, 1.0), (1.2, 0.9, 1.3), (0.8, 1.1, 0.7)]  # mass, length, hip spacing scales
LEGS = (("r", slice(7, 13), slice(6, 12)), ("l", slice(13, 19), slice(12, 18)))  # qpos, qvel slices


@pytest.fixture(scope="module", params=VARIANTS, ids=lambda v: "m{}_l{}_w{}".format(*v))
def variant(request):
  p = robots.get_robot("m2_3d", *request.param)
  with jax.enable_x64(True):
    g = jax.tree.map(jnp.asarray, robots.geometry(p, xp=np))
  return robots.build_model(p), g


def _states(m, seed, n=12):
  """Random states: body anywhere, any orientation; joints ±0.8 rad (knees 0–1.6); any rates."""
  rng = np.random.default_rng(seed)
  for _ in range(n):
    q = np.zeros(m.nq)
    q[:3] = rng.uniform(-1, 1, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(-0.8, 0.8, 12)
    q[[10, 16]] = rng.uniform(0, 1.6, 2)
    yield q, rng.normal(size=m.nv)


def _data(m, q, v):
  d = mujoco.MjData(m)
  d.qpos[:], d.qvel[:] = q, v
  mujoco.mj_forward(m, d)
  return d


def test_model_matches_table_vi():
  m = robots.build_model(robots.get_robot("m2_3d"))
  assert (m.nq, m.nv, m.nu) == (19, 18, 12)
  assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
  assert_allclose(m.body_mass.sum(), 25.0, atol=1e-9)
  body = lambda n: m.body(n).id
  assert_allclose(m.body_inertia[body("torso")], [0.230, 0.230, 0.206])
  assert_allclose(m.body_inertia[body("l_thigh")], [0.0443, 0.0443, 0.00356])
  assert_allclose(m.body_inertia[body("r_shin")], [0.0542, 0.0542, 0.00346])
  assert_allclose(m.body_inertia[body("l_foot")], [0.000363, 0.00152, 0.00170])
  assert_allclose(m.body_pos[body("l_thigh")] - m.body_pos[body("r_thigh")], [0, 0.184, 0], atol=1e-12)
  d = _data(m, np.r_[0, 0, 1, 1, 0, 0, 0, np.zeros(12)], np.zeros(18))
  corners = np.array([d.geom_xpos[m.geom(f"l_{c}").id] for c in robots3d.CORNERS])
  assert_allclose(np.ptp(corners[:, 0]), 0.20, atol=1e-12)  # foot length
  assert_allclose(np.ptp(corners[:, 1]), 0.089, atol=1e-12)  # foot width
  assert_allclose(d.xpos[body("l_foot")][2] - corners[0, 2], 0.0764 - robots.CONTACT_RADIUS, atol=1e-12)
  # The sagittal description is the planar M2's.
  planar = robots.build_model(robots.get_robot("m2"))
  for name in ("torso", "l_thigh", "l_shin", "l_foot"):
    assert_allclose(m.body_mass[body(name)], planar.body_mass[planar.body(name).id])
    assert_allclose(m.body_inertia[body(name)][1], planar.body_inertia[planar.body(name).id][1])
    assert_allclose(m.body_ipos[body(name)][[0, 2]], planar.body_ipos[planar.body(name).id][[0, 2]])


def test_forward_kinematics_and_velocities(variant):
  m, g = variant
  with jax.enable_x64(True):
    for q, v in _states(m, 0):
      d = _data(m, q, v)
      legs, rates = jax.jvp(lambda qq: k3.legs(g, qq), (jnp.asarray(q),), (k3.qpos_rate(jnp.asarray(q), jnp.asarray(v)),))
      for (leg, _, _), pts, pts_d in zip(LEGS, legs, rates):
        for name, field in (("thigh", "hip"), ("shin", "knee"), ("foot", "ankle")):
          assert_allclose(getattr(pts, field), d.xpos[m.body(f"{leg}_{name}").id], atol=1e-12)
          assert_allclose(getattr(pts, f"{name}_com"), d.xipos[m.body(f"{leg}_{name}").id], atol=1e-12)
        for c, name in enumerate(robots3d.CORNERS):
          assert_allclose(pts.corners[c], d.geom_xpos[m.geom(f"{leg}_{name}").id], atol=1e-12)
        assert_allclose(pts.foot, d.xmat[m.body(f"{leg}_foot").id].reshape(3, 3), atol=1e-12)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, m.body(f"{leg}_foot").id, vel, 0)
        assert_allclose(pts_d.ankle, vel[3:], atol=1e-10)
        assert_allclose(k3.vee(pts_d.foot @ pts.foot.T), vel[:3], atol=1e-10)
      assert_allclose(k3.com(g, jnp.asarray(q)), d.subtree_com[m.body("torso").id], atol=1e-12)


def test_joint_axes(variant):
  m, _ = variant
  with jax.enable_x64(True):
    for q, v in _states(m, 1):
      d = _data(m, q, v)
      r_body = k3.quat_mat(jnp.asarray(q[3:7]))
      for leg, qs, _ in LEGS:
        axes = np.asarray(k3.hip_axes(r_body, jnp.asarray(q[qs])))
        for col, j in enumerate(("yaw", "roll", "pitch")):
          assert_allclose(axes[:, col], d.xaxis[m.joint(f"{leg}_hip_{j}").id], atol=1e-12)


def test_stance_jacobian_keeps_the_foot_still(variant):
  """Joint rates q̇ of a leg and the body twist J q̇: MuJoCo then moves that leg's foot not at all
  (J is the body's twist over a fixed foot, so τ = Jᵀ w is eq. 1 for a body wrench w)."""
  m, g = variant
  with jax.enable_x64(True):
    for q, v in _states(m, 2):
      for side, (leg, qs, vs) in zip(k3.SIDES, LEGS):
        foot = k3.legs(g, jnp.asarray(q))[0 if leg == "r" else 1].foot
        j = np.asarray(k3.stance_jacobian(g, side, foot, jnp.asarray(q[qs])))
        twist = j @ v[vs]
        qvel = v.copy()
        qvel[:3] = twist[:3]
        qvel[3:6] = k3.quat_mat(jnp.asarray(q[3:7])).T @ twist[3:]  # the free joint's angular rate: body axes
        d = _data(m, q, qvel)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, m.body(f"{leg}_foot").id, vel, 0)
        assert_allclose(vel, 0.0, atol=1e-10)


@functools.partial(jax.jit, static_argnums=(2, 3))
@functools.partial(jax.vmap, in_axes=(None, 0, None, None))
def _leg_forces(g, q, i, side):
  """(swing_gravity, stance_gravity, the potential's central differences) of leg i at states q:
  one program per leg for every state and variant (op by op they took most of a minute)."""
  foot, ql = k3.legs(g, q)[i].foot, q[LEGS[i][1]]
  def potential(ql):  # thigh and shin as the body moves over the held foot
    p, r = k3._body_from_foot(g, side, foot, ql)
    leg_w = k3.to_world(k3.leg_in_body(g, side, ql), p, r)
    return k3.G * (g.masses[1] * leg_w.thigh_com[2] + g.masses[2] * leg_w.shin_com[2])
  fd = jax.vmap(lambda e: (potential(ql + e) - potential(ql - e)) / 2e-6)(jnp.eye(6) * 1e-6)
  return k3.swing_gravity(g, side, k3.quat_mat(q[3:7]), ql), k3.stance_gravity(g, side, foot, ql), fd


def test_leg_gravity(variant):
  """swing_gravity is MuJoCo's gravity force on a leg's joints (qfrc_bias at rest); stance_gravity
  the same for a stance leg's thigh and shin, its foot held (their potential energy's gradient)."""
  m, g = variant
  q = np.stack([q for q, _ in _states(m, 3)])
  bias = np.stack([_data(m, s, np.zeros(m.nv)).qfrc_bias for s in q])
  with jax.enable_x64(True):
    for i, (side, (_, _, vs)) in enumerate(zip(k3.SIDES, LEGS)):
      swing, stance, fd = _leg_forces(g, jnp.asarray(q), i, side)
      assert_allclose(swing, bias[:, vs], atol=1e-10)
      assert_allclose(stance, fd, atol=1e-6)


def test_rpy_round_trip():
  with jax.enable_x64(True):
    rng = np.random.default_rng(4)
    for roll, pitch, yaw in rng.uniform(-1.2, 1.2, (20, 3)):
      r = k3.rot_z(jnp.float64(yaw)) @ k3.rot_y(jnp.float64(pitch)) @ k3.rot_x(jnp.float64(roll))
      assert_allclose(k3.rpy(r), [roll, pitch, yaw], atol=1e-12)


def test_bad_hip_spacing_refused():
  with pytest.raises(ValueError, match="feet collide"):
    robots.get_robot("m2_3d", hip_spacing_scale=0.55)
  with pytest.raises(ValueError, match="3D robot only"):
    robots.get_robot("m2", hip_spacing_scale=1.2)
