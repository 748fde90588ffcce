"""Planar kinematics against C MuJoCo (float64) and against finite differences.

The model's x and z are world x and z; y is lateral (legs sit at y = ∓0.05 m) and is ignored.
"""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from mjxbiped import kinematics as kin
from mjxbiped import robots

VARIANTS = [("spring_flamingo", 1.0, 1.0), ("m2", 1.0, 1.0), ("spring_flamingo", 1.3, 0.8),
            ("m2", 0.7, 1.2), ("spring_flamingo", 1.1, 0.9, "asymmetric")]
N_CONFIGS = 24
LEG_QPOS = {"r": slice(3, 6), "l": slice(6, 9)}


def _configs(seed, n=N_CONFIGS):
  """Random qpos: hip x ±1 m, z 0.5–1.0 m, pitch ±0.4, hips ±1, knees 0–2, ankles ±0.6 rad."""
  rng = np.random.default_rng(seed)
  u = lambda lo, hi: rng.uniform(lo, hi, n)
  leg = lambda: [u(-1, 1), u(0, 2), u(-0.6, 0.6)]
  return np.stack([u(-1, 1), u(0.5, 1.0), u(-0.4, 0.4), *leg(), *leg()], axis=1)


# Both robots have thigh = shin length, so a thigh/shin mix-up would not show on them.
UNEQUAL = dataclasses.replace(robots.ROBOTS["spring_flamingo"], name="unequal", thigh_length=0.47,
                              shin_length=0.38, thigh_mass=0.6, shin_mass=0.35, foot_length=0.17,
                              ankle_height=0.05, desired_hip_height=0.76)
# The paper leaves the COM positions and the ankle's place on the foot open; robots.py picks
# symmetric values (COMs at mid-length), under which e.g. "thigh_com" and "thigh − thigh_com"
# cannot be told apart. This variant moves every such choice off its symmetric value.
ASYMMETRIC = dict(THIGH_COM_FRACTION=0.35, SHIN_COM_FRACTION=0.6, ANKLE_FROM_HEEL=0.3,
                  FOOT_COM_HEIGHT=0.3, BODY_COM_ABOVE_HIP=0.12)


@pytest.fixture(scope="module", params=VARIANTS + [("unequal", 1.0, 1.0)], ids=lambda v: "_".join(map(str, v)))
def variant(request):
  """(compiled model, float32 Geometry, float64 Geometry) of one variant."""
  name, ms, ls, *asym = request.param
  p = UNEQUAL if name == "unequal" else robots.get_robot(name, ms, ls)
  with pytest.MonkeyPatch.context() as mp:
    for k, v in (ASYMMETRIC if asym else {}).items():
      mp.setattr(robots, k, v)
    m, g32, g64 = robots.build_model(p), robots.geometry(p), robots.geometry(p, xp=np)
  if asym:
    assert abs(g64.thigh_com - g64.thigh / 2) > 0.05 and abs(g64.shin_com - g64.shin / 2) > 0.03
  return m, g32, g64


LEGS = jax.jit(jax.vmap(kin.legs, in_axes=(None, 0)))
COM = jax.jit(jax.vmap(kin.com, in_axes=(None, 0)))


def _xz(v):
  return np.asarray(v)[..., [0, 2]]


def _mujoco_forward(m, qs):
  """C MuJoCo (float64) quantities at each configuration in qs."""
  d = mujoco.MjData(m)
  ids = lambda kind, names: [mujoco.mj_name2id(m, kind, n) for n in names]
  out = []
  for q in qs:
    d.qpos[:] = q
    d.qvel[:] = 0  # qfrc_bias is then gravity alone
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
  m, g, _ = variant
  qs = _configs(1)
  qj = jnp.asarray(qs, jnp.float32)
  legs_b, com_b = LEGS(g, qj), COM(g, qj)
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


def test_geometry_matches_compiled_model(variant):
  """The controller's Geometry (float32) describes the compiled model: link masses and total
  mass (rtol 1e-6), link lengths, foot/contact offsets and COM offsets (atol 1e-7 m)."""
  m, g, _ = variant
  body = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
  geom = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
  assert_allclose(np.asarray(g.masses), m.body_mass[[body(n) for n in ("torso", "l_thigh", "l_shin", "l_foot")]],
                  rtol=1e-6)
  assert_allclose(float(g.total_mass), m.body_subtreemass[1], rtol=1e-6)
  tol = dict(rtol=0, atol=1e-7)
  for leg in robots.LEGS:
    assert_allclose(float(g.thigh), -m.body_pos[body(f"{leg}_shin")][2], **tol)
    assert_allclose(float(g.shin), -m.body_pos[body(f"{leg}_foot")][2], **tol)
    assert_allclose(float(g.heel), -m.geom_pos[geom(f"{leg}_heel")][0], **tol)
    assert_allclose(float(g.toe), m.geom_pos[geom(f"{leg}_toe")][0], **tol)
    assert_allclose(float(g.ankle_height), robots.CONTACT_RADIUS - m.geom_pos[geom(f"{leg}_toe")][2], **tol)
    assert_allclose(float(g.thigh_com), -m.body_ipos[body(f"{leg}_thigh")][2], **tol)
    assert_allclose(float(g.shin_com), -m.body_ipos[body(f"{leg}_shin")][2], **tol)
    assert_allclose(np.asarray(g.foot_com), _xz(m.body_ipos[body(f"{leg}_foot")]), **tol)
  assert_allclose(float(g.body_com), m.body_ipos[body("torso")][2], **tol)


# Batched (over configurations) and jitted once per dtype; the geometry is an argument.
_over = lambda f: jax.jit(jax.vmap(f, in_axes=(None, 0, 0)))
STANCE_J, STANCE_POSE, STANCE_G = _over(kin.stance_jacobian), _over(kin.stance_pose), _over(kin.stance_gravity)
SWING_J, SWING_G = _over(kin.swing_jacobian), _over(kin.swing_gravity)
ANKLE = jax.jit(jax.vmap(lambda g, hip, pitch, ql: kin.leg_points(g, hip, pitch, ql).ankle - hip,
                         in_axes=(None, 0, 0, 0)))


def _fd_jacobian(f, x, eps):
  """Central differences of batched f: (n, k) → (n, ...) at each row of x; (n, ..., k)."""
  x = np.asarray(x, np.float64)
  cols = []
  for j in range(x.shape[1]):
    e = np.zeros_like(x)
    e[:, j] = eps
    cols.append((np.asarray(f(x + e), np.float64) - np.asarray(f(x - e), np.float64)) / (2 * eps))
  return np.stack(cols, axis=-1)


def _legs_and_foot_angles(qs):
  """(n·2, 3) leg joint angles of both legs and their (n·2,) foot world angles, and pitches."""
  ql = np.concatenate([qs[:, 3:6], qs[:, 6:9]])
  pitch = np.concatenate([qs[:, 2], qs[:, 2]])
  return ql, pitch, pitch + ql.sum(1)


def test_stance_jacobian_matches_finite_differences(variant):
  """stance_jacobian = central FD (eps 1e-6) of stance_pose, in float64 (atol 1e-8); the
  controller's float32 Jacobian agrees with it to atol 1e-5."""
  _, g32, g = variant
  ql, _, phi = _legs_and_foot_angles(_configs(3))
  with jax.enable_x64(True):
    j = np.asarray(STANCE_J(g, phi, ql))
    fd = _fd_jacobian(lambda x: STANCE_POSE(g, phi, x), ql, 1e-6)
  assert j.dtype == np.float64 and j.shape == (len(ql), 3, 3)
  assert_allclose(j, fd, rtol=0, atol=1e-8)
  j32 = np.asarray(STANCE_J(g32, jnp.asarray(phi, jnp.float32), jnp.asarray(ql, jnp.float32)))
  assert_allclose(j32, fd, rtol=0, atol=1e-5)


def test_swing_jacobian_matches_finite_differences(variant):
  """swing_jacobian = central FD (eps 1e-6, float64, atol 1e-8) of leg_points(...).ankle − hip
  with respect to (hip, knee), at each configuration's own hip position and ankle angle;
  float32 to atol 1e-5."""
  _, g32, g = variant
  qs = _configs(4)
  ql, pitch, _ = _legs_and_foot_angles(qs)
  hip = np.concatenate([qs[:, :2], qs[:, :2]])
  with jax.enable_x64(True):
    j = np.asarray(SWING_J(g, pitch, ql))
    fd = _fd_jacobian(lambda hk: ANKLE(g, hip, pitch, np.concatenate([hk, ql[:, 2:]], 1)), ql[:, :2], 1e-6)
  assert j.dtype == np.float64 and j.shape == (len(ql), 2, 2)
  assert_allclose(j, fd, rtol=0, atol=1e-8)
  j32 = np.asarray(SWING_J(g32, jnp.asarray(pitch, jnp.float32), jnp.asarray(ql, jnp.float32)))
  assert_allclose(j32, fd, rtol=0, atol=1e-5)


def test_stance_pose_consistent_with_legs(variant):
  """For any configuration and either leg, stance_pose(foot angle, q_leg) = (hip − ankle from
  legs(), pitch q[2]) — the stance chain is the same leg read from the foot (atol 1e-5)."""
  _, g, _ = variant
  qs = jnp.asarray(_configs(5), jnp.float32)
  for leg, l in zip(robots.LEGS, LEGS(g, qs)):
    pose = np.asarray(STANCE_POSE(g, l.foot_angle, qs[:, LEG_QPOS[leg]]))
    assert_allclose(pose[:, :2], np.asarray(qs[:, :2] - l.ankle), rtol=0, atol=1e-5)
    assert_allclose(pose[:, 2], np.asarray(qs[:, 2]), rtol=0, atol=1e-5)


def test_swing_gravity_equals_mujoco_bias(variant):
  """swing_gravity(pitch, q_leg) = qfrc_bias on that leg's (hip, knee, ankle) dofs at qvel = 0.

  Exact identity: at zero velocity qfrc_bias is the generalised gravity force ∂V/∂q, and the
  subtree of a leg joint holds only that leg's links, whose heights relative to the hip depend
  only on (pitch, q_leg) — the hip position, the other leg and contact do not enter. float64
  atol 1e-9 N m; the controller's float32 to atol 2e-5 N m (torques ≲ 10 N m)."""
  m, g32, g64 = variant
  qs = _configs(6)
  ref = _mujoco_forward(m, qs)
  bias = np.concatenate([np.stack([r["qfrc_bias"][LEG_QPOS[leg]] for r in ref]) for leg in robots.LEGS])
  assert np.all(np.abs(bias).max(1) > 1e-2)
  ql, pitch, _ = _legs_and_foot_angles(qs)
  with jax.enable_x64(True):
    tau = np.asarray(SWING_G(g64, pitch, ql))
  assert_allclose(tau, bias, rtol=0, atol=1e-9)
  tau32 = SWING_G(g32, jnp.asarray(pitch, jnp.float32), jnp.asarray(ql, jnp.float32))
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
  m, g32, g64 = variant
  d = mujoco.MjData(m)
  qs = _configs(7)
  n = len(qs)
  ql, _, phi = _legs_and_foot_angles(qs)
  legs = [robots.LEGS[k // n] for k in range(2 * n)]
  potential = lambda x: np.array([[_stance_potential(m, d, legs[k], phi[k], x[k])] for k in range(len(x))])
  fd = _fd_jacobian(potential, ql, 1e-6)[:, 0]
  assert np.all(np.abs(fd).max(1) > 1e-2)
  with jax.enable_x64(True):
    tau = np.asarray(STANCE_G(g64, phi, ql))
  assert_allclose(tau, fd, rtol=0, atol=1e-6)
  tau32 = STANCE_G(g32, jnp.asarray(phi, jnp.float32), jnp.asarray(ql, jnp.float32))
  assert_allclose(np.asarray(tau32), fd, rtol=0, atol=2e-5)
