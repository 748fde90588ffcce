"""Videos: a few frames of the standing pose, rendered if GL works and encoded if ffmpeg exists;
otherwise the refusal must name what is missing. Existing outputs are never overwritten."""

import numpy as np
import pytest

from mjxbiped import controller as ctl
from mjxbiped import robots, terrain, video


@pytest.fixture(scope="module")
def scene():
  p = robots.get_robot("spring_flamingo", 1.0, 1.0)
  task = ctl.Task(swing_time=0.3, step_length=0.3, desired_speed=0.7, initial_speed=0.4, ankle_control=1.0)
  q0 = np.asarray(ctl.standing_start(robots.geometry(p), task)[0], np.float64)
  qpos = np.tile(q0, (10, 1))
  qpos[:, 0] = np.linspace(0.0, 0.9, 10)  # hip walks forward 0.9 m
  return robots.build_model(p), qpos


def test_existing_path_is_not_overwritten(scene, tmp_path, monkeypatch):
  monkeypatch.setattr(video, "frames", lambda *a: pytest.fail("rendered before the check"))
  out = tmp_path / "walk.mp4"
  out.write_bytes(b"keep")
  with pytest.raises(FileExistsError):
    video.render_video(*scene, out, fps=30)
  assert out.read_bytes() == b"keep"


def test_frames_track_the_hip(scene):
  if video.gl_available() is None:
    pytest.skip("no OpenGL backend here")
  model, qpos = scene
  f = np.stack(list(video.frames(model, qpos[[0, 0, -1]], width=160, height=120)))
  assert f.shape == (3, 120, 160, 3) and f.dtype == np.uint8 and f.std() > 5  # not blank
  diff = [np.abs(f[0].astype(int) - f[i]).mean() for i in (1, 2)]
  assert diff[0] < 0.01 and diff[1] > 1  # same pose, same image (to a few LSBs); the floor slides
  # The tracking camera keeps the robot (grey torso at the centre column) in view.
  centre = f[:, :, 78:82].astype(int)
  grey = (np.ptp(centre, axis=-1) < 12) & (centre.mean(-1) > 90)
  assert grey.sum(axis=(1, 2)).min() > 10


def test_frames_draw_the_uneven_ground(scene):
  """On a model with the ground's boxes, each frame places them around the hip: a pose 3 m
  along looks different over 5 cm steps than over a flat ground, and the same at the start
  (the flat first metre)."""
  if video.gl_available() is None:
    pytest.skip("no OpenGL backend here")
  p, qpos = robots.get_robot("spring_flamingo", 1.0, 1.0), scene[1][[0, 0]]
  qpos[1, 0] = 3.0
  model = robots.build_model(p, ground=True)
  steps, flat = (terrain.profile(0.05, 1), False), (np.zeros(terrain.PLANKS), True)
  a, b = (np.stack(list(video.frames(model, qpos, width=160, height=120, ground=g))).astype(int) for g in (steps, flat))
  assert np.abs(a[0] - b[0]).mean() < 0.01 and np.abs(a[1] - b[1]).mean() > 0.5


def test_render_video_writes_mp4(scene, tmp_path):
  if video.gl_available() is None or not video.encoder_available():
    pytest.skip("no OpenGL backend or MP4 encoder here")
  out = video.render_video(*scene, tmp_path / "sub" / "walk.mp4", fps=30, width=160, height=120)
  data = out.read_bytes()
  assert len(data) > 1000 and data[4:8] == b"ftyp"
  assert [p.name for p in out.parent.iterdir()] == ["walk.mp4"]  # no temporary left behind


def test_unavailable_is_reported(scene, tmp_path):
  gl, enc = video.gl_available(), video.encoder_available()
  if gl is not None and enc:
    pytest.skip("GL and an MP4 encoder are both available here")
  with pytest.raises(video.VideoUnavailable, match="no MP4 encoder" if not enc else "no OpenGL backend"):
    video.render_video(*scene, tmp_path / "walk.mp4", fps=30, width=160, height=120)
  assert list(tmp_path.iterdir()) == []


def test_no_gl_message(scene, tmp_path, monkeypatch):
  monkeypatch.setenv("MUJOCO_GL", "nosuchgl")
  monkeypatch.setattr(video, "_ffmpeg", lambda: "ffmpeg")  # an encoder, so GL is what fails
  with pytest.raises(video.VideoUnavailable, match=r"no OpenGL backend .*tried nosuchgl.*MUJOCO_GL"):
    video.render_video(*scene, tmp_path / "walk.mp4", fps=30)
  assert list(tmp_path.iterdir()) == []
