"""Videos of recorded walks: mujoco.Renderer offscreen, a camera tracking the hip (from the side,
or oblique for a 3D robot), ffmpeg for MP4, Pillow for GIF.

GL backend: MUJOCO_GL if set, else EGL then OSMesa, each probed in a fresh process (PyOpenGL fixes
its platform once per process, so a failed one cannot be swapped for another in-process). Frames are
encoded by imageio-ffmpeg's writer (its own static ffmpeg, or the one IMAGEIO_FFMPEG_EXE names).
Without GL or an encoder, `render_video` raises `VideoUnavailable` saying what is missing.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import itertools
import os
import pathlib
import subprocess
import sys
import tempfile

import imageio_ffmpeg
import mujoco
import numpy as np
from mujoco.rendering.classic import gl_context

from mjxbiped import terrain

BACKENDS = ("egl", "osmesa")


class VideoUnavailable(Exception):
  """No working GL backend or MP4 encoder here; the message says which and how to fix it."""


@functools.cache
def _probe(name: str) -> str | None:
  """None if backend `name` renders in a fresh process, else its last error line."""
  code = "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 16, 16)\n" \
         "r.render(); r.close()"
  try:
    r = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, MUJOCO_GL=name),
                       capture_output=True, text=True, timeout=120, check=False)
  except subprocess.TimeoutExpired:
    return "timed out"
  return None if r.returncode == 0 else (r.stderr.strip().splitlines() or [f"exit {r.returncode}"])[-1]


def _tried() -> tuple[str, ...]:
  return (os.environ["MUJOCO_GL"].strip().lower(),) if os.environ.get("MUJOCO_GL") else BACKENDS


def gl_available() -> str | None:
  """The first of MUJOCO_GL (if set) or egl, osmesa that works here; None if none does."""
  return next((n for n in _tried() if _probe(n) is None), None)


def _ffmpeg() -> str | None:
  """The ffmpeg binary imageio-ffmpeg would use; None if it has none."""
  try:
    return imageio_ffmpeg.get_ffmpeg_exe()
  except RuntimeError:
    return None


def encoder_available() -> bool:
  return _ffmpeg() is not None


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
  name = gl_available()
  if name is None:
    errors = "; ".join(f"{n}: {_probe(n)}" for n in _tried())
    raise VideoUnavailable(f"no OpenGL backend for offscreen rendering (tried {errors}); install "
                           "libegl1 (EGL) or libosmesa6 (OSMesa), or set MUJOCO_GL to one that works")
  try:  # Renderer reads gl_context.GLContext: as MUJOCO_GL=name set before `import mujoco` would
    gl_context.GLContext = importlib.import_module(f"mujoco.{name}").GLContext
    os.environ.setdefault("MUJOCO_GL", name)
    return mujoco.Renderer(model, height, width)
  except ValueError:  # size beyond the model's offscreen buffer: the caller's error
    raise
  except Exception as e:  # noqa: BLE001 (PyOpenGL and ctypes raise many kinds)
    raise VideoUnavailable(f"GL backend {name} works in a fresh process but not in this one ({e}); "
                           f"set MUJOCO_GL={name} before Python starts") from None


def frames(model: mujoco.MjModel, qpos: np.ndarray, width=640, height=480, distance=3.0, ground=None):
  """Yields a (height, width, 3) uint8 image per row of the (T, nq) `qpos`: for a planar robot a
  side view (from -y, x to the right), for a 3D one (a free joint) an oblique view from ahead on
  its right; the look-at point follows the hip in x (and y in 3D) at a fixed height, so hip
  bobbing shows. `ground`: one walker's uneven ground (`terrain.Ground`'s heights and flat), its
  boxes placed around the hip in each frame as in the walk (a model built with the ground)."""
  qpos = np.asarray(qpos, np.float64)
  free = model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
  distance = distance * 0.8 if free else distance  # the oblique view looks along the walk: nearer
  z = 2 if free else 1  # the hip height's qpos index
  cam = mujoco.MjvCamera()
  cam.type = mujoco.mjtCamera.mjCAMERA_FREE
  cam.azimuth, cam.elevation, cam.distance = (135.0, -18.0, distance) if free else (90.0, -10.0, distance)
  cam.lookat[:] = (0.0, 0.0, 0.7 * qpos[0, z])
  data = mujoco.MjData(model)
  with _renderer(model, width, height) as renderer:
    for q in qpos:
      data.qpos[:] = q
      if ground is not None:
        data.mocap_pos[:] = terrain.window(*ground, q[0])
      mujoco.mj_forward(model, data)
      cam.lookat[0] = q[0]
      if free:
        cam.lookat[1] = q[1]
      renderer.update_scene(data, cam)
      yield renderer.render()


def _check(model, qpos, path, fps, width, height):
  path = pathlib.Path(path)
  if path.exists():
    raise FileExistsError(f"video: {path} exists already")
  qpos = np.asarray(qpos, np.float64)
  if qpos.ndim != 2 or qpos.shape[1] != model.nq or len(qpos) == 0:
    raise ValueError(f"video: qpos must be (T > 0, {model.nq}), got {qpos.shape}")
  if not fps > 0 or width % 2 or height % 2:
    raise ValueError(f"video: need fps > 0 and even width, height; got {fps}, {width}x{height}")
  return path, qpos


def render_gif(model: mujoco.MjModel, qpos: np.ndarray, path, fps: float, width=400, height=300,
               distance=3.0, ground=None) -> pathlib.Path:
  """Writes the (T, nq) `qpos` series as a looping GIF at `fps` (Pillow, matplotlib's own
  dependency): small enough to show in a README (`ground` as `frames`'). Never overwrites `path`."""
  from PIL import Image
  path, qpos = _check(model, qpos, path, fps, width, height)
  images = [Image.fromarray(f).quantize(colors=32) for f in frames(model, qpos, width, height, distance, ground)]
  path.parent.mkdir(parents=True, exist_ok=True)
  with tempfile.TemporaryDirectory(prefix=".video.", dir=path.parent) as tmpdir:
    tmp = os.path.join(tmpdir, path.name)
    images[0].save(tmp, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0, optimize=True)
    os.link(tmp, path)  # fails, rather than overwrites, if `path` appeared meanwhile
  return path


def render_video(model: mujoco.MjModel, qpos: np.ndarray, path, fps: float, width=640, height=480,
                 distance=3.0, ground=None) -> pathlib.Path:
  """Writes the (T, nq) `qpos` series as an H.264 MP4 at `fps` (`ground` as `frames`'); never
  overwrites `path`."""
  path, qpos = _check(model, qpos, path, fps, width, height)
  if _ffmpeg() is None:
    raise VideoUnavailable("no MP4 encoder: imageio-ffmpeg found no ffmpeg binary; install ffmpeg "
                           "(e.g. apt-get install ffmpeg) or set IMAGEIO_FFMPEG_EXE to one")
  images = frames(model, qpos, width, height, distance, ground)
  first = next(images)  # GL fails here, before any file is made
  path.parent.mkdir(parents=True, exist_ok=True)
  with tempfile.TemporaryDirectory(prefix=".video.", dir=path.parent) as tmpdir, contextlib.closing(images):
    tmp = os.path.join(tmpdir, path.name)
    writer = imageio_ffmpeg.write_frames(tmp, (width, height), fps=fps, codec="libx264", macro_block_size=1,
                                         ffmpeg_log_level="error")
    writer.send(None)  # starts ffmpeg
    try:
      for image in itertools.chain([first], images):
        writer.send(np.ascontiguousarray(image))
      writer.close()  # waits for ffmpeg to finish the file
    except OSError as e:  # ffmpeg died; imageio-ffmpeg's message carries its log
      raise VideoUnavailable(f"ffmpeg failed: {str(e).strip().splitlines()[-1]}") from None
    finally:
      writer.close()
    os.link(tmp, path)  # fails, rather than overwrites, if `path` appeared meanwhile
  return path
