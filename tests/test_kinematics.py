"""Planar kinematics against C MuJoCo (float64) and against finite differences.

The model's x and z are world x and z; y is lateral (legs sit at y = ∓0.05 m) and is ignored.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjxbiped import kinematics as kin
from mjxbiped import robots

VARIANTS = [("spring_flamingo", 1.0, 1.0), ("m2", 1.0, 1.0), ("spring_flamingo", 1.3, 0.8),
            ("m2", 0.7, 1.2)]
N_CONFIGS = 24
LEG_QPOS = {"r": slice(3, 6), "l": slice(6, 9)}


def _configs(seed, n=N_CONFIGS):
  """Random qpos: hip x ±1 m, z 0.5–1.0 m, pitch ±0.4, hips ±1, knees 0–2, ankles ±0.6 rad."""
  rng = np.random.default_rng(seed)
  u = lambda lo, hi: rng.uniform(lo, hi, n)
  leg = lambda: [u(-1, 1), u(0, 2), u(-0.6, 0.6)]
  return np.stack([u(-1, 1), u(0.5, 1.0), u(-0.4, 0.4), *leg(), *leg()], axis=1)


@pytest.fixture(scope="module", params=VARIANTS, ids=lambda v: f"{v[0]}_m{v[1]}_l{v[2]}")
def variant(request):
  name, ms, ls = request.param
  p = robots.get_robot(name, ms, ls)
  return p, robots.build_model(p)


def _xz(v):
  return np.asarray(v)[..., [0, 2]]


def _mujoco_forward(m, qs, qvel=None):
  """C MuJoCo (float64) quantities at each configuration in qs."""
  d = mujoco.MjData(m)
  ids = lambda kind, names: [mujoco.mj_name2id(m, kind, n) for n in names]
  out = []
  for q in qs:
    d.qpos[:] = q
    d.qvel[:] = 0 if qvel is None else qvel
    mujoco.mj_forward(m, d)
    r = dict(subtree_com=_xz(d.subtree_com[1]), qfrc_bias=d.qfrc_bias.copy(), torso=_xz(d.xpos[1]))
    for leg in robots.LEGS:
      thigh, shin, foot = ids(mujoco.mjtObj.mjOBJ_BODY, [f"{leg}_thigh", f"{leg}_shin", f"{leg}_foot"])
      heel, toe = ids(mujoco.mjtObj.mjOBJ_GEOM, [f"{leg}_heel", f"{leg}_toe"])
      xmat = d.xmat[foot].reshape(3, 3)
      r[leg] = dict(knee=_xz(d.xpos[shin]), ankle=_xz(d.xpos[foot]), heel=_xz(d.geom_xpos[heel]),
                    toe=_xz(d.geom_xpos[toe]), thigh_com=_xz(d.xipos[thigh]),
                    shin_com=_xz(d.xipos[shin]), foot_com=_xz(d.xipos[foot]),
                    foot_angle=np.arctan2(xmat[0, 2], xmat[0, 0]))
    out.append(r)
  return out


def test_leg_points_and_com_match_mujoco(variant):
  """legs(): knee, ankle, heel/toe sphere centres, link COMs and the foot's world angle; com():
  the torso subtree COM — against mj_forward's xpos / geom_xpos / xipos / xmat / subtree_com,
  float32 geometry against float64 MuJoCo, atol 1e-5 m (positions ≲ 2 m; float32 rounding ~2e-7)."""
  p, m = variant
  g = robots.geometry(p)
  qs = _configs(1)
  legs_b, com_b = jax.jit(jax.vmap(lambda q: (kin.legs(g, q), kin.com(g, q))))(jnp.asarray(qs, jnp.float32))
  ref = _mujoco_forward(m, qs)
  for k, r in enumerate(ref):
    assert_allclose(r["torso"], qs[k, :2], atol=1e-12)  # the hip is (qpos x, qpos z)
    for i, leg in enumerate(robots.LEGS):
      ours = jax.tree.map(lambda a: np.asarray(a[k]), legs_b[i])
      for field in ("knee", "ankle", "heel", "toe", "thigh_com", "shin_com", "foot_com"):
        assert_allclose(getattr(ours, field), r[leg][field], rtol=0, atol=1e-5,
                        err_msg=f"config {k} leg {leg} {field}")
      da = float(ours.foot_angle) - r[leg]["foot_angle"]
      assert abs(np.arctan2(np.sin(da), np.cos(da))) < 1e-5, (k, leg)
    assert_allclose(np.asarray(com_b[k]), r["subtree_com"], rtol=0, atol=1e-5, err_msg=f"config {k}")


def test_com_uses_compiled_masses(variant):
  """kinematics.com weights links by the geometry's masses: it must agree with MuJoCo's
  mass-weighted COM (atol 1e-5) and not with the unweighted mean of the link COMs."""
  p, m = variant
  g = robots.geometry(p)
  q = _configs(2, 1)[0]
  r = _mujoco_forward(m, [q])[0]
  c = np.asarray(kin.com(g, jnp.asarray(q, jnp.float32)))
  assert_allclose(c, r["subtree_com"], atol=1e-5)
  assert_allclose(float(g.total_mass), m.body_subtreemass[1], rtol=1e-6)


def _fd_jacobian(f, x, eps):
  x = np.asarray(x, np.float64)
  cols = []
  for j in range(x.size):
    e = np.zeros_like(x)
    e[j] = eps
    cols.append((np.asarray(f(x + e), np.float64) - np.asarray(f(x - e), np.float64)) / (2 * eps))
  return np.stack(cols, axis=-1)


def test_stance_jacobian_matches_finite_differences(variant):
  """stance_jacobian = central FD (eps 1e-6) of stance_pose, in float64 (atol 1e-8); the
  controller's float32 Jacobian agrees with it to atol 1e-5."""
  p, _ = variant
  qs = _configs(3, 8)
  g32 = robots.geometry(p)
  with jax.enable_x64(True):
    g = robots.geometry(p, xp=np)
    for q in qs:
      for ql in (q[3:6], q[6:9]):
        phi = float(q[2] + ql.sum())
        j = np.asarray(kin.stance_jacobian(g, phi, jnp.asarray(ql)))
        assert j.dtype == np.float64 and j.shape == (3, 3)
        fd = _fd_jacobian(lambda x: kin.stance_pose(g, phi, jnp.asarray(x)), ql, 1e-6)
        assert_allclose(j, fd, rtol=0, atol=1e-8)
        j32 = np.asarray(kin.stance_jacobian(g32, jnp.float32(phi), jnp.asarray(ql, jnp.float32)))
        assert_allclose(j32, fd, rtol=0, atol=1e-5)


def test_swing_jacobian_matches_finite_differences(variant):
  """swing_jacobian = central FD (eps 1e-6, float64, atol 1e-8) of leg_points(...).ankle − hip
  with respect to (hip, knee), at the configuration's own ankle angle; float32 to atol 1e-5."""
  p, _ = variant
  qs = _configs(4, 8)
  g32 = robots.geometry(p)
  with jax.enable_x64(True):
    g = robots.geometry(p, xp=np)
    for q in qs:
      hip = jnp.asarray(q[:2])
      for ql in (q[3:6], q[6:9]):
        j = np.asarray(kin.swing_jacobian(g, q[2], jnp.asarray(ql)))
        assert j.dtype == np.float64 and j.shape == (2, 2)
        ankle = lambda hk: kin.leg_points(g, hip, q[2], jnp.asarray(np.append(hk, ql[2]))).ankle - hip
        fd = _fd_jacobian(ankle, ql[:2], 1e-6)
        assert_allclose(j, fd, rtol=0, atol=1e-8)
        j32 = np.asarray(kin.swing_jacobian(g32, jnp.float32(q[2]), jnp.asarray(ql, jnp.float32)))
        assert_allclose(j32, fd, rtol=0, atol=1e-5)


def test_stance_pose_consistent_with_legs(variant):
  """For any configuration and either leg, stance_pose(foot angle, q_leg) = (hip − ankle from
  legs(), pitch q[2]) — the stance chain is the same leg read from the foot (atol 1e-5)."""
  p, _ = variant
  g = robots.geometry(p)
  for q in _configs(5, 12):
    qj = jnp.asarray(q, jnp.float32)
    for leg, l in zip(robots.LEGS, kin.legs(g, qj)):
      pose = np.asarray(kin.stance_pose(g, l.foot_angle, qj[LEG_QPOS[leg]]))
      assert_allclose(pose[:2], np.asarray(qj[:2] - l.ankle), rtol=0, atol=1e-5)
      assert_allclose(pose[2], q[2], rtol=0, atol=1e-5)


def test_swing_gravity_equals_mujoco_bias(variant):
  """swing_gravity(pitch, q_leg) = qfrc_bias on that leg's (hip, knee, ankle) dofs at qvel = 0.

  Exact identity: at zero velocity qfrc_bias is the generalised gravity force ∂V/∂q, and the
  subtree of a leg joint holds only that leg's links, whose heights relative to the hip depend
  only on (pitch, q_leg) — the hip position, the other leg and contact do not enter. float64
  atol 1e-9 N m; the controller's float32 to atol 2e-5 N m (torques ≲ 10 N m)."""
  p, m = variant
  qs = _configs(6)
  ref = _mujoco_forward(m, qs)
  g32 = robots.geometry(p)
  for q, r in zip(qs, ref):
    for leg in robots.LEGS:
      bias = r["qfrc_bias"][LEG_QPOS[leg]]
      assert np.abs(bias).max() > 1e-2
      with jax.enable_x64(True):
        tau = np.asarray(kin.swing_gravity(robots.geometry(p, xp=np), q[2], jnp.asarray(q[LEG_QPOS[leg]])))
      assert_allclose(tau, bias, rtol=0, atol=1e-9)
      tau32 = kin.swing_gravity(g32, jnp.float32(q[2]), jnp.asarray(q[LEG_QPOS[leg]], jnp.float32))
      assert_allclose(np.asarray(tau32), bias, rtol=0, atol=2e-5)


def _stance_potential(m, d, leg, foot_angle, q_leg, ankle_xz=(0.3, 0.1)):
  """G Σ m z of the stance thigh and shin from C MuJoCo, with the foot held at `foot_angle` and
  its ankle at `ankle_xz`: pitch = foot angle − Σ q_leg, hip placed so the ankle lands there."""
  q = np.zeros(m.nq)
  q[LEG_QPOS[leg]] = q_leg
  q[2] = foot_angle - np.sum(q_leg)
  d.qpos[:] = q
  mujoco.mj_kinematics(m, d)
  foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_foot")
  q[:2] = np.asarray(ankle_xz) - _xz(d.xpos[foot])
  d.qpos[:] = q
  mujoco.mj_kinematics(m, d)
  assert_allclose(_xz(d.xpos[foot]), ankle_xz, atol=1e-12)
  bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{b}") for b in ("thigh", "shin")]
  return -m.opt.gravity[2] * sum(m.body_mass[b] * d.xipos[b][2] for b in bodies)


def test_stance_gravity_matches_mujoco_potential(variant):
  """stance_gravity is ∂V/∂q_leg of the stance thigh + shin with the chain rooted at the foot.

  It is not a qfrc_bias slice (the model's tree is rooted at the torso), so the reference is the
  central FD (eps 1e-6) of that potential evaluated by C MuJoCo kinematics and masses, with the
  foot angle and ankle held fixed: float64 atol 1e-6 N m, float32 atol 2e-5 N m."""
  p, m = variant
  d = mujoco.MjData(m)
  g32 = robots.geometry(p)
  for q in _configs(7, 8):
    for leg in robots.LEGS:
      ql = q[LEG_QPOS[leg]]
      phi = float(q[2] + ql.sum())
      fd = _fd_jacobian(lambda x: np.array([_stance_potential(m, d, leg, phi, x)]), ql, 1e-6)[0]
      assert np.abs(fd).max() > 1e-2
      with jax.enable_x64(True):
        tau = np.asarray(kin.stance_gravity(robots.geometry(p, xp=np), phi, jnp.asarray(ql)))
      assert_allclose(tau, fd, rtol=0, atol=1e-6)
      tau32 = kin.stance_gravity(g32, jnp.float32(phi), jnp.asarray(ql, jnp.float32))
      assert_allclose(np.asarray(tau32), fd, rtol=0, atol=2e-5)
