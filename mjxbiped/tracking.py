"""Speed tracking under schedules of ẋ_d: saved learners (greedy) and the LIP heuristic walk the
same schedules, on MJX or on C MuJoCo (`reference.walk_batch`, controller and CMAC in float64);
per stride commanded ẋ_d, achieved ẋ′ (eq. 7) and mean hip speed; the RMS error over the
settled strides (`speed.settled`); a Fig. 13-style figure.

A learner without ẋ_d among its inputs (a constant-speed S3) walks with its own policy; for
every walker the stance ankle's speed control (eq. 4) takes the commanded ẋ_d.
"""

from __future__ import annotations

import pathlib
import time
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjxbiped import checkpoint, cli, learn, plots, policies, reference, replay, results, rollout, speed, walk
from mjxbiped import controller as ctl

STRIDE_FIELDS = ("policy", "learner", "seed", "schedule", "stride", "time", "commanded", "vpcom", "mean_speed", "settled")
MIN_STRIDE_S = 0.2  # no stride is shorter than the shortest swing time of Tables III-IV


def max_strides(duration: float) -> int:
  """Strides a StrideLog holds for a walk of `duration` s: more than can begin in it."""
  return int(duration / MIN_STRIDE_S) + 2


def _commands(schedules, rows):
  batch = [speed.command(schedules[r], jax.random.key(0)) for r in rows]  # listed: the key is unused
  return jax.tree.map(lambda *xs: jnp.stack(xs), *batch)


def run_learners(saved: replay.Saved, learners: Sequence[int], schedules: Sequence[speed.Schedule],
                 duration: float, engine: str = "mjx"):
  """Every (learner, schedule) pair walks `duration` s, learner-major, on `engine` (mjx: one
  jitted call). Returns (walking metric dicts, StrideLog with a leading batch axis; numpy)."""
  cfg = saved.cfg
  insts = replay.instances(saved, learners, [{}] * len(schedules))
  rows = np.repeat(np.asarray(learners), len(schedules))
  states = jax.tree.map(lambda x: np.asarray(x)[rows], saved.agents)
  cmds = _commands(schedules, np.tile(np.arange(len(schedules)), len(learners)))
  scale = cfg.impl.commanded and cfg.command.scale_step
  if engine == "c":
    return _walk_c(cfg.impl.action, replay.greedy(cfg, jnp.float64), states, insts, cfg.impl.bounds, duration,
                   cfg.timestep, cmds, scale)
  env, dt = walk.build_batch(insts, cfg.timestep, cfg.impl.bounds)
  fn = speed.simulate(cfg.impl.action, replay.greedy(cfg), int(round(duration / dt)), max_strides(duration), scale)
  sim, log = fn(env, jax.tree.map(jnp.asarray, states), cmds)
  return _walkers(rollout.summarize(jax.device_get(sim.metrics), dt)), jax.device_get(log)


def run_heuristic(inst: walk.Instance, schedules: Sequence[speed.Schedule], duration: float, timestep=None,
                  engine: str = "mjx"):
  """The LIP foot placement (S1 action), given the commanded ẋ_d, walks every schedule."""
  (env, pp), dt = walk.heuristic_inputs([inst] * len(schedules), timestep)
  policy = lambda p, obs, v: policies.lip_foot_placement(p._replace(desired_speed=v), obs)
  cmds = _commands(schedules, range(len(schedules)))
  if engine == "c":
    return _walk_c(ctl.FOOT_X, policy, jax.device_get(pp), [inst] * len(schedules), rollout.S1_BOUNDS, duration,
                   timestep, cmds, False)
  sim, log = speed.simulate(ctl.FOOT_X, policy, int(round(duration / dt)), max_strides(duration))(env, pp, cmds)
  return _walkers(rollout.summarize(jax.device_get(sim.metrics), dt)), jax.device_get(log)


def _walk_c(action, policy, pparams, insts, bounds, duration, timestep, cmds, scale):
  m, _, _, log = reference.walk_batch(action, policy, pparams, insts, bounds, duration, timestep=timestep,
                                      commands=jax.device_get(cmds), scale_step=scale,
                                      max_strides=max_strides(duration))
  return _walkers(m), log


def _walkers(m):
  """Per walker, from `rollout.summarize`'s metrics (either engine): fell and seconds walked."""
  return [dict(fell=bool(f), walked_s=float(w)) for f, w in zip(m["fell"], m["walked_s"])]


def saved_bounds(directory, step=None) -> tuple[float, float, float]:
  """The failure bounds (V_l, V_u, Z_l) of a checkpoint's implementation, read from its
  metadata only (nothing compiles)."""
  meta = checkpoint.Checkpoints(directory, read_only=True).meta(step)
  try:
    return learn.IMPLEMENTATIONS[meta["run"]["learn"]["implementation"]].bounds
  except (KeyError, TypeError):
    raise checkpoint.CheckpointError(f"{directory}: its run description is unreadable") from None


def walker_row(log_one, settle: int, seconds: float) -> tuple[dict, dict]:
  """(the walker's tracking errors, its per-stride table) from its StrideLog, over the strides
  that begin within `seconds`."""
  s = speed.strides(log_one)
  s = {k: v[s["time"] < seconds] for k, v in s.items()}
  mask = speed.settled(s["commanded"], settle)
  s["settled"] = mask
  return dict(strides=len(mask), settled_strides=int(mask.sum()),
              rms_vpcom=speed.rms(s["vpcom"], s["commanded"], mask),
              rms_mean_speed=speed.rms(s["mean_speed"], s["commanded"], mask)), s


def summarize(rows: Sequence[dict]) -> dict:
  """Across walkers of one (policy, schedule): fraction walking it to its end and the median /
  90th percentile of the walkers' RMS errors (over walkers with at least one settled stride)."""
  out = dict(walkers=len(rows), walked_whole=float(np.mean([r["walked_whole"] for r in rows])))
  for name in ("rms_vpcom", "rms_mean_speed"):
    v = np.asarray([r[name] for r in rows], float)
    v = v[np.isfinite(v)]
    out[f"{name}_median"] = float(np.median(v)) if len(v) else float("nan")
    out[f"{name}_p90"] = float(np.percentile(v, 90)) if len(v) else float("nan")
  return out


def median_walker(rows: Sequence[dict]) -> int:
  """Index of the walker with the median RMS ẋ′ error (the lower middle), the one plotted."""
  v = np.asarray([r["rms_vpcom"] for r in rows], float)
  order = np.argsort(np.where(np.isfinite(v), v, np.inf), kind="stable")
  return int(order[(np.isfinite(v).sum() - 1) // 2]) if np.isfinite(v).any() else 0


def figure(panels: dict, seconds: dict, path, title: str):
  """Fig. 13's speed panel per (policy row, schedule column): ẋ_d as a step line, ẋ′ per stride
  (dots) and the stride's mean hip speed (line), over each schedule's `seconds` (a fall shows as
  the end of the lines). `panels[(policy, schedule)]` = (strides, label)."""
  schedule_names = list(seconds)
  policies_ = list(dict.fromkeys(p for p, _ in panels))
  fig = plots._figure(max(6.0, 4.2 * len(schedule_names)), 2.3 * len(policies_) + 0.4)
  axes = fig.subplots(len(policies_), len(schedule_names), squeeze=False, sharey=True)
  for i, pol in enumerate(policies_):
    for j, name in enumerate(schedule_names):
      ax = axes[i, j]
      if (pol, name) not in panels:
        ax.set_axis_off()
        continue
      s, label = panels[(pol, name)]
      if len(s["time"]):
        ax.step(s["time"], s["commanded"], where="post", color="k", lw=1.2, label="ẋ_d commanded")
        ax.plot(s["time"], s["mean_speed"], color="C0", lw=1.0, label="mean hip speed of the stride")
        ax.plot(s["time"], s["vpcom"], ".", color="C3", ms=3, label="ẋ′ (eq. 7)")
      ax.set_title(f"{pol}\n{name}: {label}", fontsize="x-small")
      ax.set_xlim(0, seconds[name])
      ax.grid(alpha=0.3)
      if j == 0:
        ax.set_ylabel("hip speed (m/s)")
      if i == len(policies_) - 1:
        ax.set_xlabel("time (s)")
  handles, labels = axes[0, 0].get_legend_handles_labels()
  fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize="small", frameon=False)  # off the data
  return plots._save(fig, path, title)


def schedule_seconds(name: str, pairs) -> float:
  """How long a schedule is walked: a named one its evaluation length, else 10 s past its last change."""
  return speed.NAMED_SECONDS.get(name, pairs[-1][0] + 10.0)


def compare(runs: Sequence[str], saved: Sequence[replay.Saved], learners: Sequence[int], pairs: dict,
            lengths: dict, settle: int, out: pathlib.Path, engine: str = "mjx"):
  """The learners of the first run (`learners`), every learner of the others, and the LIP
  heuristic (on the first run's task) walk each schedule (`pairs[name]`, walked `lengths[name]`
  s) on `engine`; writes out/tracking.json (per policy and schedule, and per walker),
  strides.csv and tracking.png, and prints the table."""
  names = list(pairs)
  schedules = [speed.listed(p) for p in pairs.values()]
  duration = max(lengths.values())
  print(f"{len(names)} schedule(s) of ẋ_d, {duration:g} s walked, {len(runs)} run(s) and the LIP heuristic, on "
        f"{'C MuJoCo' if engine == 'c' else 'MJX'}", flush=True)
  t0 = time.perf_counter()
  walkers = []  # (policy label, learner, seed, metrics, log) per walk, schedule-minor
  for i, (d, sv) in enumerate(zip(runs, saved)):
    ks = list(learners) if i == 0 else list(range(len(sv.who)))
    metrics, logs = run_learners(sv, ks, schedules, duration, engine)
    label = f"{sv.cfg.implementation} ({pathlib.Path(d).parent.name or d})"
    walkers += [(label, k, sv.who.seeds[k], metrics[j], cli.take(logs, j))
                for j, k in enumerate(np.repeat(ks, len(names)))]
  inst = saved[0].who.conditions[saved[0].who.cond[learners[0]]]
  metrics, logs = run_heuristic(inst, schedules, duration, saved[0].cfg.timestep, engine)
  walkers += [(f"LIP heuristic ({inst.robot})", -1, None, metrics[j], cli.take(logs, j)) for j in range(len(names))]
  print(f"walked in {time.perf_counter() - t0:.1f} s wall")

  rows, strides_of, per_stride = {}, {}, []
  for i, (label, k, seed, m, log) in enumerate(walkers):
    name = names[i % len(names)]
    err, s = walker_row(log, settle, lengths[name])
    rows.setdefault((label, name), []).append(
        dict(learner=k, seed=seed, walked_whole=m["walked_s"] >= lengths[name] - 1e-6, **m, **err))
    strides_of.setdefault((label, name), []).append(s)
    per_stride += [dict(policy=label, learner=k, seed=seed, schedule=name, stride=j, time=float(s["time"][j]),
                        commanded=float(s["commanded"][j]), vpcom=float(s["vpcom"][j]),
                        mean_speed=float(s["mean_speed"][j]), settled=bool(s["settled"][j]))
                   for j in range(len(s["time"]))]
  table, panels = [], {}
  for (label, name), rs in rows.items():
    summ = summarize(rs)
    table.append(dict(policy=label, schedule=name, seconds=lengths[name], **summ))
    pick = median_walker(rs)
    panels[(label, name)] = (strides_of[(label, name)][pick], f"RMS ẋ′ {rs[pick]['rms_vpcom']:.3f} m/s"
                             + (f" (seed {rs[pick]['seed']}, the median)" if len(rs) > 1 else ""))
    print(f"  {label:32s} {name:10s} walked it {summ['walked_whole']:.0%}  RMS ẋ′ median {summ['rms_vpcom_median']:.3f} "
          f"p90 {summ['rms_vpcom_p90']:.3f}  mean speed median {summ['rms_mean_speed_median']:.3f} "
          f"p90 {summ['rms_mean_speed_p90']:.3f} m/s")
  record = dict(engine=engine, schedules={n: pairs[n] for n in names}, seconds=lengths, settle_strides=settle,
                runs=list(runs), table=table,
                walkers=[dict(policy=p, schedule=n, **r) for (p, n), rs in rows.items() for r in rs])
  results.write_json(out / "tracking.json", record)
  results.write_csv(out / "strides.csv", per_stride, STRIDE_FIELDS)
  figure(panels, lengths, out / "tracking.png", f"ẋ_d and speeds per stride (RMS from stride {settle} after a change)")
  print(f"tracking table, strides and figure in {out}")
