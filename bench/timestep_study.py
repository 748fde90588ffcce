"""How large a physics time step the walking controller tolerates, on MJX and on C MuJoCo.

A learning sweep's wall time is its slowest learner's sequential physics steps times the
per-step latency, so a larger step would cut it directly. For each robot and each --dts
value, the LIP heuristic (walk.Instance defaults: T_s 0.3 s, standing start at 0.4 m/s,
ankle control on) walks --duration s on:
  mjx  the fast solver options of assets/scene.xml at that step (`walk.run_heuristic`, the
       robots of one step in one batch),
  c    C MuJoCo with the same options at that step (`reference.walk_c`, solver "fast"),
and once per robot on C MuJoCo at --fine-dt with the default solver (Newton 100 / line search
50, eulerdamp on), the reference the others are compared with. Per run: fell, walked_s, mean
speed, hip height and step length; MJX rows add MJX - C at the same step; all rows add the
difference from the fine reference.

Diagnosis (skip with --no-diagnosis), on the robots of --diag-robots:
  analytic  the explicit-Euler stability numbers of the controller's damping terms at each
            step: for a term -k x - b v on a mode of effective inertia I, MuJoCo's Euler
            (velocity first, then position) is stable iff c = b dt / I < 2 and
            a + 2 c < 4 with a = k dt^2 / I. I comes from the mass matrix at the standing
            start (swing foot: the foot's absolute angle driven by the ankle torque, with
            the body held and with it free; swing ankle: the Cartesian spring-damper
            through the hip and knee; stance height / pitch / ankle speed terms: whole body).
  gains     MJX walks of --diag-duration s at each --diag-dts step with one controller gain
            family scaled at a time (the controller's gains are not changed anywhere else).
  growth    at --growth-dt, the per-step ratio of the swing foot's angular velocity over
            the first strides, against the eigenvalue the analytic numbers predict.

Writes a JSON with device, versions, date, command; refuses to overwrite without --overwrite.

  python bench/timestep_study.py [--duration 100] [--out bench/results/timestep_heuristic_cpu.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import pathlib
import platform
import sys
import time
from importlib import metadata

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjxbiped import controller as ctl
from mjxbiped import kinematics as kin
from mjxbiped import policies, reference, robots, rollout, walk

# Gain families scaled one at a time in the diagnosis (name → {Gains field: factor}).
VARIANTS = {
    "baseline": {},
    "b_foot/2": {"b_foot": 0.5},
    "k_foot/2": {"k_foot": 0.5},
    "k_foot,b_foot/2": {"k_foot": 0.5, "b_foot": 0.5},
    "b_foot*2": {"b_foot": 2.0},
    "b_swing/2": {"b_swing": 0.5},
    "k_swing,b_swing/2": {"k_swing": 0.5, "b_swing": 0.5},
    "b_z/2": {"b_z": 0.5},
    "b_pitch/2": {"b_pitch": 0.5},
    "b_ankle/2": {"b_ankle": 0.5},
}


def _floats(list_arg: str):
  return [float(v) for v in list_arg.split(",") if v]


def _clean(r: dict) -> dict:
  return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v) if isinstance(v, (float, np.floating)) else v)
          for k, v in r.items()}


def explicit_stability(b: float, k: float, dt: float, inv_inertia: float) -> dict:
  """c = b dt / I, a = k dt² / I, the largest |eigenvalue| of semi-implicit Euler on
  I x'' = -k x - b x', and whether it is < 1 (stable iff c < 2 and a + 2 c < 4)."""
  c, a = b * dt * inv_inertia, k * dt * dt * inv_inertia
  lam = np.roots([1.0, -(2.0 - c - a), 1.0 - c])
  return dict(c=c, a=a, max_abs_eig=float(np.max(np.abs(lam))), eigs=[complex(x) for x in lam],
              stable=bool(c < 2 and a + 2 * c < 4))


def analytic(robot: str, dts) -> dict:
  """Effective inertias of the controller's damped modes at the standing start, and their
  explicit-Euler stability numbers at each step (left leg swinging, as in the first stride)."""
  inst = walk.Instance(robot=robot)
  p = robots.get_robot(robot)
  m = robots.build_model(p)
  d = mujoco.MjData(m)
  g = robots.geometry(p)
  task = ctl.Task(*(jnp.float32(v) for v in (inst.swing_time, inst.step_length, inst.desired_speed,
                                              inst.initial_speed, 1.0)))
  qpos, _ = ctl.standing_start(g, task)
  d.qpos[:] = np.asarray(qpos, np.float64)
  mujoco.mj_forward(m, d)
  M = np.zeros((m.nv, m.nv))
  mujoco.mj_fullM(m, d, M)
  Minv = np.linalg.inv(M)
  L = slice(6, 9)  # left hip, knee, ankle
  c_foot = np.asarray(jax.jacfwd(lambda q: kin.legs(g, q)[1].foot_angle)(qpos), np.float64)
  e_ank = np.eye(m.nv)[8]
  inv_free = float(c_foot @ Minv @ e_ank)  # foot-angle rate per ankle torque impulse, body free
  inv_held = float(c_foot[L] @ np.linalg.inv(M[L, L]) @ e_ank[L])  # body (and stance leg) held
  # Swing ankle: world ankle velocity per Cartesian force through the swing Jacobian (hip, knee).
  j_ankle = np.asarray(jax.jacfwd(lambda q: kin.legs(g, q)[1].ankle)(qpos), np.float64)  # 2 × nv
  j_sw = np.asarray(kin.swing_jacobian(g, qpos[2], qpos[6:9]), np.float64)  # 2 × 2 (hip, knee)
  S = np.zeros((2, m.nv))
  S[0, 6] = S[1, 7] = 1.0
  lam_sw_held = float(np.max(np.real(np.linalg.eigvals(j_ankle[:, L] @ np.linalg.inv(M[L, L]) @ S[:, L].T @ j_sw.T))))
  lam_sw_free = float(np.max(np.real(np.linalg.eigvals(j_ankle @ Minv @ S.T @ j_sw.T))))
  total = float(np.sum(m.body_mass))
  i_body = float(M[2, 2])  # body pitch, about the hip, legs included
  j_st = np.asarray(kin.stance_jacobian(g, jnp.float32(0.0), qpos[3:6]), np.float64)
  gains = inst.gains()
  # Linear region of eq. 4: f_x = B_a (v - v_d) / J_xa pushes the whole mass.
  b_ankle_x = gains.b_ankle / abs(j_st[0, 2])
  modes = {
      "swing foot (k_foot, b_foot), body held": (gains.k_foot, gains.b_foot, inv_held),
      "swing foot (k_foot, b_foot), body free": (gains.k_foot, gains.b_foot, inv_free),
      "swing ankle (k_swing, b_swing), body held": (gains.k_swing, gains.b_swing, lam_sw_held),
      "swing ankle (k_swing, b_swing), body free": (gains.k_swing, gains.b_swing, lam_sw_free),
      "stance height (k_z, b_z), whole mass": (gains.k_z, gains.b_z, 1.0 / total),
      "stance pitch (k_pitch, b_pitch), body pitch": (gains.k_pitch, gains.b_pitch, 1.0 / i_body),
      "stance ankle speed (B_a / J_xa), whole mass": (0.0, b_ankle_x, 1.0 / total),
  }
  out = dict(robot=robot, effective_inertia={k: 1.0 / v[2] for k, v in modes.items()}, by_dt=[])
  for dt in dts:
    row = dict(timestep_s=dt)
    for name, (k, b, inv) in modes.items():
      s = explicit_stability(b, k, dt, inv)
      s["eigs"] = [[e.real, e.imag] for e in s["eigs"]]
      row[name] = s
    out["by_dt"].append(row)
  out["max_stable_dt_s"] = {}  # the largest step each damped mode allows
  for name, (k, b, inv) in modes.items():
    # a + 2c < 4 ⇔ k inv dt² + 2 b inv dt - 4 < 0; c < 2 ⇔ dt < 2 / (b inv).
    root = (-2 * b * inv + math.sqrt((2 * b * inv) ** 2 + 16 * k * inv)) / (2 * k * inv) if k > 0 else 2.0 / (b * inv)
    out["max_stable_dt_s"][name] = min(root, 2.0 / (b * inv))
  return out


def gain_screen(robot: str, dts, duration: float) -> list[dict]:
  """MJX walks with one gain family scaled at a time: one batch (one compile) per step."""
  inst = walk.Instance(robot=robot)
  base = inst.gains()
  names = list(VARIANTS)
  gl = [base._replace(**{f: getattr(base, f) * s for f, s in VARIANTS[n].items()}) for n in names]
  rows = []
  for dt in dts:
    (env, _), dt_ = walk.heuristic_inputs([inst] * len(names), timestep=dt)
    env = env._replace(gains=walk._stack(gl))
    coeffs = jnp.asarray([robots.ROBOTS[robot].lip] * len(names), jnp.float32)
    pp = jax.vmap(policies.lip_params)(env.geom, env.gains, env.task, coeffs)
    n = int(round(duration / dt_))
    t0 = time.perf_counter()
    sim, _ = rollout.simulate(ctl.FOOT_X, policies.lip_foot_placement, n)(env, pp)
    met = rollout.summarize(jax.device_get(sim.metrics), dt_)
    wall = time.perf_counter() - t0
    for k, name in enumerate(names):
      r = {key: v[k] for key, v in met.items()}
      r.update(robot=robot, timestep_s=dt, variant=name, scaled=VARIANTS[name], duration_s=n * dt_)
      rows.append(_clean(r))
      print(f"  diag {robot:16s} dt={dt:.4f} {name:18s} fell={bool(r['fell'])!s:5s} walked={r['walked_s']:7.3f}s "
            f"v={r['mean_speed_mps']:.3f} z={r['mean_hip_height_m']:.4f}", flush=True)
    print(f"  ({len(names)} variants, {n} steps, {wall:.0f} s with compile)", flush=True)
  return rows


def growth(robot: str, dt: float, duration: float, predicted: dict) -> dict:
  """Per-step ratio of the swing (left) foot's absolute angular velocity at step `dt`, baseline
  gains, over the first `duration` s, recorded every physics step."""
  inst = walk.Instance(robot=robot)
  _, series = walk.run_heuristic([inst], duration, record_every=1, timestep=dt)
  g = robots.geometry(robots.get_robot(robot))
  q, v = np.asarray(series.qpos[0]), np.asarray(series.qvel[0])
  rate_fn = jax.jit(jax.vmap(lambda a, b: jax.jvp(lambda x: kin.legs(g, x)[1].foot_angle, (a,), (b,))[1]))
  rate = np.asarray(rate_fn(jnp.asarray(q), jnp.asarray(v)), np.float64)
  alive = np.asarray(series.alive[0])
  n = int(min(len(rate), np.argmin(alive) if not alive.all() else len(rate)))
  ratio = rate[1:n] / np.where(np.abs(rate[:n - 1]) > 1e-9, rate[:n - 1], np.nan)
  return dict(robot=robot, timestep_s=dt, t_s=[float(t) for t in np.asarray(series.time[0])[:n]],
              foot_angle_rate=[float(x) for x in rate[:n]], ratio=[float(x) for x in ratio],
              state=[int(s) for s in np.asarray(series.state[0])[:n]],
              predicted_eigs=predicted)


def main():
  ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  ap.add_argument("--duration", type=float, default=100.0)
  ap.add_argument("--robots", default="spring_flamingo,m2")
  ap.add_argument("--dts", default="0.001,0.002,0.003,0.004,0.005", help="comma list of time steps (s)")
  ap.add_argument("--fine-dt", type=float, default=0.0005, help="step of the C default-solver reference (s)")
  ap.add_argument("--no-diagnosis", action="store_true")
  ap.add_argument("--diag-robots", default="spring_flamingo,m2")
  ap.add_argument("--diag-dts", default="0.002,0.003,0.004,0.005")
  ap.add_argument("--diag-duration", type=float, default=20.0)
  ap.add_argument("--growth-dt", type=float, default=0.004)
  ap.add_argument("--out", default="bench/results/timestep_heuristic_cpu.json")
  ap.add_argument("--overwrite", action="store_true")
  args = ap.parse_args()
  out = pathlib.Path(args.out)
  if out.exists() and not args.overwrite:
    sys.exit(f"{out} exists; pass --overwrite to replace it, or --out")
  names = args.robots.split(",")
  dts = _floats(args.dts)
  try:
    for dt in dts + [args.fine_dt] + _floats(args.diag_dts) + [args.growth_dt]:
      robots.check_timestep(dt)
    for r in names + args.diag_robots.split(","):
      walk.Instance(robot=r).validate()
    if not math.isfinite(args.duration) or args.duration <= 0 or not args.diag_duration > 0:
      raise ValueError(f"--duration/--diag-duration must be positive, got {args.duration}/{args.diag_duration}")
  except ValueError as e:
    sys.exit(f"bad arguments: {e}")
  insts = [walk.Instance(robot=r) for r in names]
  dev = jax.devices()[0]

  rows, fine = [], {}
  for inst in insts:
    r, wall = reference.walk_c(inst, args.duration, "default", timestep=args.fine_dt)
    r.update(timestep_s=args.fine_dt, wall_s=wall, role="fine reference")
    fine[inst.robot] = r
    rows.append(_clean(r))
    print(f"{inst.robot:16s} dt={args.fine_dt:.4f} c   default fell={r['fell']!s:5s} walked={r['walked_s']:6.1f}s "
          f"v={r['mean_speed_mps']:.3f} z={r['mean_hip_height_m']:.4f}  ({wall:.0f} s)", flush=True)
  for dt in dts:
    t0 = time.perf_counter()
    mjx_recs, _ = walk.run_heuristic(insts, args.duration, record_every=0, timestep=dt)
    mjx_wall = time.perf_counter() - t0
    for inst, m in zip(insts, mjx_recs):
      c, wall = reference.walk_c(inst, args.duration, "fast", timestep=dt)
      m.update(engine="mjx", solver="fast", timestep_s=dt, wall_s=mjx_wall, wall_note="whole batch, compile included")
      c.update(timestep_s=dt, wall_s=wall)
      m["d_speed_mjx_minus_c"] = m["mean_speed_mps"] - c["mean_speed_mps"]
      m["d_hip_mjx_minus_c"] = m["mean_hip_height_m"] - c["mean_hip_height_m"]
      for r in (m, c):
        f = fine[inst.robot]
        r["physics_steps_per_duration"] = int(round(args.duration / dt))
        r["d_speed_vs_fine"] = r["mean_speed_mps"] - f["mean_speed_mps"]
        r["d_hip_vs_fine"] = r["mean_hip_height_m"] - f["mean_hip_height_m"]
        rows.append(_clean(r))
        extra = (f" mjx-c: dv={r['d_speed_mjx_minus_c']:+.4f} dz={r['d_hip_mjx_minus_c']:+.4f}"
                 if r["engine"] == "mjx" else "")
        print(f"{inst.robot:16s} dt={dt:.4f} {r['engine']:4s}{r['solver']:7s} fell={r['fell']!s:5s} "
              f"walked={r['walked_s']:6.1f}s v={r['mean_speed_mps']:.3f} z={r['mean_hip_height_m']:.4f} "
              f"step={r['mean_step_length_m']:.3f}{extra}", flush=True)

  diagnosis = None
  if not args.no_diagnosis:
    diag_robots = args.diag_robots.split(",")
    an = [analytic(r, sorted(set(dts + _floats(args.diag_dts)))) for r in diag_robots]
    for a in an:
      print(f"analytic {a['robot']}: largest stable step per damped mode (explicit Euler):")
      for name, v in a["max_stable_dt_s"].items():
        print(f"  {name:46s} I_eff={a['effective_inertia'][name]:.5g}  dt_max={v * 1e3:7.2f} ms")
    screen = [row for r in diag_robots for row in gain_screen(r, _floats(args.diag_dts), args.diag_duration)]
    a_sf = an[0]
    pred = next(row for row in a_sf["by_dt"] if abs(row["timestep_s"] - args.growth_dt) < 1e-12) \
        if any(abs(row["timestep_s"] - args.growth_dt) < 1e-12 for row in a_sf["by_dt"]) else None
    pred = {k: v for k, v in pred.items() if k.startswith("swing foot")} if pred else None
    gr = growth(diag_robots[0], args.growth_dt, 0.3, pred)
    print(f"growth {gr['robot']} dt={gr['timestep_s']}: swing-foot angle rate, first 40 steps (rad/s):")
    print("  " + " ".join(f"{x:+.3g}" for x in gr["foot_angle_rate"][:40]))
    print("  ratios: " + " ".join(f"{x:+.2f}" for x in gr["ratio"][:40]))
    diagnosis = dict(analytic=an, gain_screen=screen, gain_screen_duration_s=args.diag_duration, growth=gr)

  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps(dict(
      what="LIP heuristic walks vs physics time step: MJX and C MuJoCo (fast solver), C default-solver fine reference",
      duration_s=args.duration, timesteps_s=dts, fine_reference=dict(timestep_s=args.fine_dt, solver="default"),
      instance=dict(vars(walk.Instance())), options="assets/scene.xml (Euler, iterations 1, ls_iterations 4, "
      "eulerdamp off) with opt.timestep replaced",
      command="python " + " ".join(sys.argv), date=datetime.datetime.now(datetime.UTC).isoformat(),
      device=dict(kind=dev.device_kind, platform=dev.platform, host=platform.platform(),
                  processor=platform.processor() or platform.machine(), cpus=os.cpu_count(),
                  loadavg=os.getloadavg()),
      versions={p: metadata.version(p) for p in ("jax", "jaxlib", "mujoco", "mujoco-mjx")},
      runs=rows, diagnosis=diagnosis), indent=1, default=float))

  print("\nrobot            dt(ms)  engine      fell   walked_s  speed   hip     step    dv(mjx-c) dz(mjx-c)")
  for r in rows:
    tag = f"{r['engine']}/{r['solver']}"
    extra = f"  {r['d_speed_mjx_minus_c']:+.4f}   {r['d_hip_mjx_minus_c']:+.4f}" if "d_speed_mjx_minus_c" in r else ""
    print(f"{r['robot']:16s} {r['timestep_s'] * 1e3:5.2f}   {tag:11s} {r['fell']!s:5s}  {r['walked_s']:7.2f}  "
          f"{r['mean_speed_mps']:.3f}  {r['mean_hip_height_m']:.4f}  {r['mean_step_length_m']:.3f}{extra}")
  print("->", out)


if __name__ == "__main__":
  main()
