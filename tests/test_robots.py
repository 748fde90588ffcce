"""Robot models: parameters → compiled MuJoCo models → one batched mjx.Model.

References: paper Tables V/VI (total masses), `Robot` times the scale factors (what the
compiled model must hold), and `mjx.put_model` of each variant's own MjModel (what a slice of
`robots.stack_models` must step like).
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from numpy.testing import assert_allclose

from mjxbiped import controller as ctl
from mjxbiped import robots
from mjxbiped import walk

SF, M2 = "spring_flamingo", "m2"
TABLE_TOTAL_MASS = {SF: 12.04, M2: 25.00}  # kg, Tables V and VI
SCALES = [(1.0, 1.0), (1.3, 1.0), (1.0, 0.8), (0.7, 1.2)]
BODIES = ("torso", "r_thigh", "r_shin", "r_foot", "l_thigh", "l_shin", "l_foot")
# Both robots have thigh = shin length; this made-up one does not, so that a thigh/shin mix-up
# (or any two parameters swapped) shows.
UNEQUAL = "unequal"
PARAMS = {SF: robots.ROBOTS[SF], M2: robots.ROBOTS[M2],
          UNEQUAL: dataclasses.replace(
              robots.ROBOTS[SF], name=UNEQUAL, body_mass=9.0, thigh_mass=0.6, shin_mass=0.35,
              foot_mass=0.2, body_inertia=0.11, thigh_inertia=0.013, shin_inertia=0.008,
              foot_inertia=0.0011, thigh_length=0.47, shin_length=0.38, ankle_height=0.05,
              foot_length=0.17, desired_hip_height=0.76)}


@pytest.fixture(scope="module")
def models():
  """Compiled models keyed by (robot, mass_scale, length_scale); C compiles only, cheap."""
  return {(name, ms, ls): robots.build_model(PARAMS[name].scaled(ms, ls))
          for name in PARAMS for ms, ls in SCALES}


def _body(m, name):
  return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def _geom(m, name):
  return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)


@pytest.mark.parametrize("name", [SF, M2])
def test_compiles_with_table_total_mass(models, name):
  """Nominal model compiles; subtree mass of the torso = Table V/VI total (to 1e-9 kg)."""
  m = models[(name, 1.0, 1.0)]
  assert (m.nq, m.nv, m.nu) == (9, 9, 6)
  assert [m.joint(i).name for i in range(m.njnt)] == list(robots.JOINTS)
  assert [m.actuator(i).name for i in range(m.nu)] == list(robots.ACTUATORS)
  assert_allclose(m.body_subtreemass[1], TABLE_TOTAL_MASS[name], rtol=0, atol=1e-9)
  assert_allclose(m.body_mass.sum(), TABLE_TOTAL_MASS[name], rtol=0, atol=1e-9)
  assert_allclose(float(robots.geometry(robots.get_robot(name)).total_mass), TABLE_TOTAL_MASS[name],
                  rtol=1e-6)


@pytest.mark.parametrize("name", [SF, M2, UNEQUAL])
@pytest.mark.parametrize("ms,ls", SCALES)
def test_body_parameters_match_params_times_scales(models, name, ms, ls):
  """Masses, inertias (× ms·ls²), COM offsets, link lengths and contact spheres (× ls) of the
  compiled model equal Robot × scales, to 1e-12 (float64 arithmetic only)."""
  m = models[(name, ms, ls)]
  p = PARAMS[name]
  mass = dict(torso=p.body_mass, thigh=p.thigh_mass, shin=p.shin_mass, foot=p.foot_mass)
  inertia = dict(torso=p.body_inertia, thigh=p.thigh_inertia, shin=p.shin_inertia, foot=p.foot_inertia)
  foot, heel = p.foot_length * ls, robots.ANKLE_FROM_HEEL * p.foot_length * ls
  ipos = dict(torso=(0, robots.BODY_COM_ABOVE_HIP * ls),
              thigh=(0, -robots.THIGH_COM_FRACTION * p.thigh_length * ls),
              shin=(0, -robots.SHIN_COM_FRACTION * p.shin_length * ls),
              foot=(foot / 2 - heel, -robots.FOOT_COM_HEIGHT * p.ankle_height * ls))
  tol = dict(rtol=1e-12, atol=1e-12)
  for b in BODIES:
    link = b.split("_")[-1]
    i = _body(m, b)
    assert_allclose(m.body_mass[i], mass[link] * ms, **tol, err_msg=b)
    assert_allclose(m.body_inertia[i], [inertia[link] * ms * ls**2] * 3, **tol, err_msg=b)
    assert_allclose(m.body_ipos[i][[0, 2]], ipos[link], **tol, err_msg=b)
    assert_allclose(m.body_iquat[i], [1, 0, 0, 0], **tol, err_msg=b)
  for leg in robots.LEGS:
    assert_allclose(m.body_pos[_body(m, f"{leg}_shin")], [0, 0, -p.thigh_length * ls], **tol)
    assert_allclose(m.body_pos[_body(m, f"{leg}_foot")], [0, 0, -p.shin_length * ls], **tol)
    z = -p.ankle_height * ls + robots.CONTACT_RADIUS
    assert_allclose(m.geom_pos[_geom(m, f"{leg}_heel")], [-heel, 0, z], **tol)
    assert_allclose(m.geom_pos[_geom(m, f"{leg}_toe")], [foot - heel, 0, z], **tol)
    for end in ("heel", "toe"):
      assert_allclose(m.geom_size[_geom(m, f"{leg}_{end}")][0], robots.CONTACT_RADIUS, **tol)
  total = p.body_mass + 2 * (p.thigh_mass + p.shin_mass + p.foot_mass)
  assert_allclose(m.body_subtreemass[1], total * ms, rtol=1e-12)


@pytest.mark.parametrize("name", [SF, M2, UNEQUAL])
@pytest.mark.parametrize("ms,ls", SCALES[1:])
def test_scaled_variants_have_compiled_derived_quantities(models, name, ms, ls):
  """Derived (compiler-computed) fields of a scaled build follow the scales exactly (rtol 1e-9):
  subtree masses × ms; dof_invweight0 (diag of M⁻¹ at qpos0) × 1/ms on the slides (x, z) and
  × 1/(ms·ls²) on the hinges, since every length and COM offset scales by ls. A model built
  nominally and then edited (body_mass only) would keep the nominal values and fail this."""
  nom, m = models[(name, 1.0, 1.0)], models[(name, ms, ls)]
  assert_allclose(m.body_subtreemass, nom.body_subtreemass * ms, rtol=1e-9)
  expected = nom.dof_invweight0 / ms
  expected[2:] /= ls**2
  assert_allclose(m.dof_invweight0, expected, rtol=1e-9)
  assert not np.allclose(m.dof_invweight0, nom.dof_invweight0, rtol=1e-3)


# -- stack_models ------------------------------------------------------------------------------

STACK_VARIANTS = [(SF, 1.0, 1.0), (SF, 1.3, 0.9), (M2, 0.8, 1.1)]
N_STACK_STEPS = 20


def _static_fields(obj, prefix=""):
  """{path: value} of the non-array (static, treedef) fields of an mjx Model."""
  out = {}
  if dataclasses.is_dataclass(obj):
    for f in dataclasses.fields(obj):
      out.update(_static_fields(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name))
  elif not isinstance(obj, jax.Array):
    out[prefix] = obj
  return out


def _same(a, b):
  try:
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))
  except Exception:  # pylint: disable=broad-except
    return a == b


def _roll(model, d, ctrl):
  def f(d, u):
    d = mjx.step(model, d.replace(ctrl=u))
    return d, (d.qpos, d.qvel)
  return jax.lax.scan(f, d, ctrl)[1]


@pytest.fixture(scope="module")
def stack_case():
  task = ctl.Task(*(jnp.float32(v) for v in (0.3, 0.3, 0.7, 0.4, 1.0)))
  own = [robots.build_model(robots.get_robot(*v)) for v in STACK_VARIANTS]
  own_mx = [mjx.put_model(m) for m in own]
  d0 = []
  for v, mx in zip(STACK_VARIANTS, own_mx):
    qpos, qvel = ctl.standing_start(robots.geometry(robots.get_robot(*v)), task)
    d0.append(mjx.make_data(mx).replace(qpos=qpos, qvel=qvel))
  ctrl = jax.random.uniform(jax.random.PRNGKey(0), (len(own), N_STACK_STEPS, 6), minval=-5.0, maxval=5.0)
  return own, own_mx, d0, ctrl


def test_stack_models_slices_equal_own_models(stack_case):
  """Each slice of every array leaf equals that variant's own put_model leaf exactly; the static
  fields taken from the first variant differ from the others' only in names and the hfield
  bounding radii (used only for height-field collisions, which these scenes do not have)."""
  own, own_mx, _, _ = stack_case
  batched = robots.stack_models(own)
  leaves_b, tree_b = jax.tree.flatten(batched)
  assert all(x.shape[0] == len(own) for x in leaves_b)
  for i, mx in enumerate(own_mx):
    leaves, tree = jax.tree.flatten(mx)
    assert len(leaves) == len(leaves_b)
    for lb, l in zip(leaves_b, leaves):
      np.testing.assert_array_equal(np.asarray(lb[i]), np.asarray(l))
  allowed = {"names", "_impl.geom_rbound_hfield"}
  s0 = _static_fields(own_mx[0])
  for mx in own_mx[1:]:
    s = _static_fields(mx)
    assert s.keys() == s0.keys()
    differ = {k for k in s if not _same(s[k], s0[k])}
    assert {k for k in differ if not k.startswith("name_")} <= allowed, differ
  axes = jax.tree.leaves(robots.model_axes(batched))
  assert len(axes) == len(leaves_b) and set(axes) == {0}


def test_stack_models_steps_like_own_models(stack_case):
  """vmap over the batched model of 20 mjx.steps from each variant's standing start with fixed
  random torques (±5 N m) = the same steps with each variant's own put_model (SF nominal, SF
  ms 1.3 / ls 0.9, M2 ms 0.8 / ls 1.1 mixed). Both are float32 XLA programs of the same ops,
  but vmap changes XLA's fusion, so they agree to float32 rounding, not bit for bit: measured
  qpos ≤ 4e-7, qvel ≤ 7e-5 (velocities reach 10 rad/s under these torques); asserted qpos atol
  2e-6, qvel atol 2e-4, against ≥ 0.25 between neighbouring variants."""
  own, own_mx, d0, ctrl = stack_case
  batched = robots.stack_models(own)
  d0_b = jax.tree.map(lambda *x: jnp.stack(x), *d0)
  run_b = jax.jit(jax.vmap(_roll, in_axes=(robots.model_axes(batched), 0, 0)))
  q_b, v_b = run_b(batched, d0_b, ctrl)
  run = jax.jit(_roll)
  for i, (mx, d) in enumerate(zip(own_mx, d0)):
    q, v = run(mx, d, ctrl[i])
    assert np.all(np.isfinite(np.asarray(q)))
    assert_allclose(np.asarray(q_b[i]), np.asarray(q), rtol=0, atol=2e-6, err_msg=str(STACK_VARIANTS[i]))
    assert_allclose(np.asarray(v_b[i]), np.asarray(v), rtol=0, atol=2e-4, err_msg=str(STACK_VARIANTS[i]))
  # The variants really differ (else the test could not tell slices apart).
  assert np.abs(np.asarray(q_b[0] - q_b[1])).max() > 0.1
  assert np.abs(np.asarray(q_b[1] - q_b[2])).max() > 0.1


def test_stack_models_repeated_models(stack_case):
  """A batch may name one compiled model several times (instances sharing a variant): its
  slices are that model's leaves, in the order given."""
  own, own_mx, _, _ = stack_case
  order = [2, 0, 2, 1, 0]
  batched = robots.stack_models([own[i] for i in order])
  leaves_b = jax.tree.leaves(batched)
  for k, i in enumerate(order):
    for lb, l in zip(leaves_b, jax.tree.leaves(own_mx[i])):
      np.testing.assert_array_equal(np.asarray(lb[k]), np.asarray(l))
      assert lb.dtype == l.dtype


def test_stack_models_refuses_empty():
  with pytest.raises(ValueError, match="no models"):
    robots.stack_models([])


# -- refusals ----------------------------------------------------------------------------------

class _NoMujoco:
  """Stands in for the mujoco / mjx modules: any use means a compile was attempted."""

  def __getattr__(self, name):
    raise AssertionError(f"MuJoCo used ({name}) before the bad parameter was refused")


@pytest.fixture
def no_compile(monkeypatch):
  monkeypatch.setattr(robots, "mujoco", _NoMujoco())
  monkeypatch.setattr(robots, "mjx", _NoMujoco())


@pytest.mark.parametrize("field,value", [
    ("body_mass", -1.0), ("body_mass", 0.0), ("foot_mass", 0.0), ("shin_inertia", -0.01),
    ("thigh_length", 0.0), ("foot_length", -0.1), ("body_mass", math.nan), ("thigh_inertia", math.inf),
    ("mass_scale", -1.0), ("length_scale", 0.0), ("length_scale", math.nan)])
def test_bad_params_refused_naming_field(no_compile, field, value):
  """A non-positive, NaN or infinite field → ValueError naming the field, before any MuJoCo call."""
  with pytest.raises(ValueError, match=field):
    robots.build_model(dataclasses.replace(robots.ROBOTS[SF], **{field: value}))


@pytest.mark.parametrize("field,value", [("mass_scale", -1.0), ("mass_scale", 0.0),
                                         ("length_scale", -2.0), ("mass_scale", math.nan),
                                         ("length_scale", math.inf)])
def test_get_robot_refuses_bad_scales(no_compile, field, value):
  with pytest.raises(ValueError, match=field):
    robots.build_model(robots.get_robot(M2, **{field: value}))


def test_get_robot_refuses_unknown_name(no_compile):
  with pytest.raises(ValueError, match="robot") as e:
    robots.get_robot("atlas")
  assert "atlas" in str(e.value)


def test_unreachable_hip_height_refused():
  with pytest.raises(ValueError, match="desired_hip_height"):
    dataclasses.replace(robots.ROBOTS[SF], desired_hip_height=0.9)


def test_build_batch_refuses_before_compiling(no_compile):
  """walk.build_batch validates every instance before compiling the first one."""
  good = walk.Instance()
  with pytest.raises(ValueError, match="length_scale"):
    walk.build_batch([good, walk.Instance(robot=M2, length_scale=-1.0)])
  with pytest.raises(ValueError, match="robot"):
    walk.build_batch([good, walk.Instance(robot="atlas")])


# -- a robot of one's own ----------------------------------------------------------------------

@pytest.fixture
def long_legs():
  """Spring Flamingo with longer, heavier legs under its own name, registered for one test."""
  robot = robots.register(dataclasses.replace(
      robots.SPRING_FLAMINGO, name="sf_long_legs", thigh_length=0.46, shin_length=0.44, thigh_mass=0.6,
      shin_mass=0.4, desired_hip_height=0.78))
  yield robot
  del robots.ROBOTS[robot.name]


def test_a_registered_robot_compiles_and_walks(long_legs):
  """One record defines a robot (body, gains, LIP coefficients): once registered, its name runs
  through the normal API: its model holds its own lengths and masses, and the LIP heuristic
  walks it (1 s) at its own hip height."""
  name = long_legs.name
  m = robots.build_model(robots.get_robot(name))
  assert_allclose(m.body_pos[_body(m, "r_shin")], [0, 0, -0.46], rtol=0, atol=1e-12)
  assert_allclose(m.body_pos[_body(m, "r_foot")], [0, 0, -0.44], rtol=0, atol=1e-12)
  assert_allclose(m.body_subtreemass[1], 10.0 + 2 * (0.6 + 0.4 + 0.25), rtol=1e-12)
  inst = walk.Instance(robot=name)
  assert inst.gains() == robots.SPRING_FLAMINGO.gains
  (r,), _ = walk.run_heuristic([inst], 1.0, record_every=0)
  assert r["robot"] == name and not r["fell"] and r["walked_s"] == pytest.approx(1.0), r
  assert abs(r["mean_hip_height_m"] - 0.78) < 0.03, r
  with pytest.raises(ValueError, match="already registered"):
    robots.register(long_legs)
  with pytest.raises(ValueError, match=f"unknown robot 'atlas'; known: .*{name}"):
    walk.Instance(robot="atlas").validate()
