"""The physics time step option: `robots.build_model(p, timestep)` and the walk / reference
entry points that pass it on. Bad values are refused before anything compiles; the default
(None) keeps the scene's step, model bit for bit."""

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjxbiped import reference, robots, walk

SF = "spring_flamingo"
SCENE_DT = float(ET.parse(robots.SCENE).getroot().find("option").get("timestep"))
BAD = [0.0, -0.002, math.nan, math.inf, -math.inf, 0.0101, 1.0, True, "0.002"]


class _NoMujoco:
  """Stands in for the mujoco / mjx modules: any use means a compile was attempted."""

  def __getattr__(self, name):
    raise AssertionError(f"MuJoCo used ({name}) before the bad timestep was refused")


@pytest.fixture
def no_compile(monkeypatch):
  monkeypatch.setattr(robots, "mujoco", _NoMujoco())
  monkeypatch.setattr(robots, "mjx", _NoMujoco())


def _saved(m: mujoco.MjModel) -> bytes:
  buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
  mujoco.mj_saveModel(m, None, buf)
  return buf.tobytes()


@pytest.mark.parametrize("bad", BAD)
def test_bad_timestep_refused_before_compiling(no_compile, bad):
  p = robots.get_robot(SF)
  with pytest.raises(ValueError, match="timestep"):
    robots.build_model(p, timestep=bad)
  with pytest.raises(ValueError, match="timestep"):
    walk.build_batch([walk.Instance()], timestep=bad)
  with pytest.raises(ValueError, match="timestep"):
    walk.run_heuristic([walk.Instance()], 1.0, timestep=bad)
  with pytest.raises(ValueError, match="timestep"):
    reference.walk_c(walk.Instance(), 1.0, timestep=bad)


@pytest.mark.parametrize("dt", [0.0005, 0.003, 0.004, robots.MAX_TIMESTEP])
def test_timestep_reaches_the_model(dt):
  m = robots.build_model(robots.get_robot(SF), timestep=dt)
  assert m.opt.timestep == dt


def test_default_unchanged():
  """None gives the scene's time step, and the very model that no argument gives."""
  for name in robots.ROBOTS:
    p = robots.get_robot(name)
    default = robots.build_model(p)
    assert default.opt.timestep == SCENE_DT == 0.002
    assert _saved(robots.build_model(p, timestep=None)) == _saved(default)
  assert walk.build_batch([walk.Instance()])[1] == SCENE_DT


def test_batch_and_walks_use_the_timestep():
  """A batch built at 0.004 s steps at 0.004 s: its model, its dt, and the step count of a walk
  (MJX and C) follow it."""
  insts = [walk.Instance(), walk.Instance(robot="m2")]
  env, dt = walk.build_batch(insts, timestep=0.004)
  assert dt == 0.004
  np.testing.assert_allclose(np.asarray(env.model.opt.timestep), 0.004, rtol=1e-7)
  records, series = walk.run_heuristic(insts[1:], 0.2, record_every=10, timestep=0.004)
  assert records[0]["duration_s"] == pytest.approx(0.2)
  assert series.time.shape == (1, 5)  # 50 steps of 4 ms, sampled every 10th
  np.testing.assert_allclose(series.time[0, -1], 0.2, rtol=1e-5)
  c, _ = reference.walk_c(insts[1], 0.2, timestep=0.004)
  assert not c["fell"] and c["walked_s"] == pytest.approx(0.2)
