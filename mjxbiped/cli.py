"""Command-line pieces shared by train.py and eval.py: swept options, output folders.

Everything here validates on the host, so a bad command line is refused before any compile.
"""

from __future__ import annotations

import argparse
import pathlib

import jax
import numpy as np

from mjxbiped import robots, sweep
from mjxbiped.controller import FOOT_X
from mjxbiped.walk import Instance

# Swept options, one per `walk.Instance` field: name → (cast, default, help). Each takes `v`,
# `a,b,c` or `LO:HI:N`.
SWEPT = {
    "robot": (str, "spring_flamingo", f"one of {', '.join(robots.ROBOTS)} (a list sweeps them)"),
    "mass_scale": (float, "1.0", "factor on every link's mass (and inertia)"),
    "length_scale": (float, "1.0", "factor on every length (links, foot, desired hip height)"),
    "swing_time": (float, "0.3", "swing time T_s in s when it is not learned; paper range [0.2, 1.0]"),
    "step_length": (float, "0.3", "desired step length in m when the swing time is learned"),
    "initial_speed": (float, "0.4", "hip speed of the standing start, m/s"),
    "desired_speed": (float, "0.7", "desired walking speed, m/s"),
    "ankle_control": (sweep.on_off, "on", "on: stance-ankle speed control (eq. 4-6); off: limp ankle"),
    "ankle_gain": (float, None, "B_a of eq. 4, stance-ankle torque per m/s of speed error (N s)"),
    "hip_spacing_scale": (float, "1.0", "factor on a 3D robot's hip spacing and step width (m2_3d only)"),
    "frontal_plan": (str, "stride", "a 3D robot's lateral foot placement (m2_3d only): stride (planned at stride "
                                    "start by the LIP prediction) or capture (re-aimed every control step at the "
                                    "capture point, the stance ankle roll moving the CoP toward the DCM)"),
    "gain_law": (str, "nominal", "the controller's gains: nominal (the robot's on every variant) or scaled "
                                 "(carried to each variant's mass and lengths, docs/modelling.md)"),
    # Disturbances (walk.Instance): a sweep over one gives the fraction walking against its magnitude.
    "slope": (float, "0", "ground slope in degrees, uphill positive, within ±30"),
    "push": (float, "0", "one forward push on the body, an impulse in N s (negative: backward)"),
    "lateral_push": (float, "0", "one sideways push toward +y in N s (m2_3d only), with --push's timing"),
    "push_phase": (float, "0.5", "when the push comes: this fraction of the swing time into its stride, in [0, 1]"),
    "push_stride": (int, "10", "the push's stride: the one after this many touch-downs"),
    "sensor_noise": (float, "0", "σ of Gaussian noise on every position the controller reads (m, rad); 10 σ on rates"),
    "noise_seed": (int, "0", "the sensor noise's draws (a list gives several realisations)"),
    "ground_height": (float, "0", "uneven ground: random steps 0.2 m long up to this height in m, within [0, 0.1]"),
    "ground_seed": (int, "0", "the uneven ground's step heights (a list gives several grounds)"),
}


def add_swept_args(ap: argparse.ArgumentParser, names):
  """The swept options `names`, parsed to None when not given (a preset or SWEPT's default
  fills them in later; a default of None leaves the value to the robot's configuration)."""
  for name in names:
    _, default, help_ = SWEPT[name]
    ap.add_argument("--" + name.replace("_", "-"), dest=name, default=None,
                    help=f"{help_} [swept; default {default or "the robot's"}]")


def param_label(action: str) -> str:
  """Axis label of the swing parameter a policy sets (controller.FOOT_X or SWING_TIME)."""
  return "u: x_ha^f (m)" if action == FOOT_X else "u: T_s (s)"


def swept_values(args, names=None) -> dict[str, list]:
  names = names or [n for n in SWEPT if getattr(args, n, None) is not None]
  return {n: sweep.parse_values(n.replace("_", "-"), getattr(args, n), SWEPT[n][0]) for n in names}


def instances_from_args(args):
  """(list of walk.Instance, swept values) from parsed args; validated, nothing compiled."""
  swept = swept_values(args)
  instances = [Instance(**combo).validate() for combo in sweep.product(swept)]
  if len({i.dims for i in instances}) > 1:
    raise ValueError(f"--robot: planar and 3D robots cannot share a batch (their models differ in layout); "
                     f"run {', '.join(sorted({i.robot for i in instances if i.dims == 3}))} on its own")
  return instances, swept


def prepare_out(path, files, overwrite: bool, hint: str = "--overwrite to replace it") -> pathlib.Path:
  """Creates output dir `path`; refuses to replace any of `files` there unless `overwrite`."""
  out = pathlib.Path(path)
  existing = [f for f in files if (out / f).exists()]
  if existing and not overwrite:
    raise ValueError(f"{out} already holds {', '.join(existing)} of an earlier run; pass {hint}, "
                     "or choose another --out")
  out.mkdir(parents=True, exist_ok=True)
  return out


def format_metrics(r: dict) -> str:
  return (f"  {r['robot']:15s} mass×{r['mass_scale']:.3f} length×{r['length_scale']:.3f}  "
          f"{'FELL' if r['fell'] else 'ok  '} walked {r['walked_s']:6.1f} s  v {r['mean_speed_mps']:.3f} m/s  "
          f"hip {r['mean_hip_height_m']:.3f} m  step {r['mean_step_length_m']:.3f} m  steps {r['steps']}"
          + (f"  ended by {r['cause']}" if r["fell"] and "cause" in r else ""))


def take(tree, k):
  """Instance k of a batched pytree of numpy arrays."""
  return jax.tree.map(lambda x: np.asarray(x)[k], tree)


def window(rec, t0: float, t1: float):
  """The samples of a one-instance series with t0 <= time <= t1."""
  keep = (np.asarray(rec.time) >= t0 - 1e-9) & (np.asarray(rec.time) <= t1 + 1e-9)
  return jax.tree.map(lambda x: np.asarray(x)[keep], rec)


def geometry_of(inst):
  return robots.geometry(robots.get_robot(*inst.variant))
