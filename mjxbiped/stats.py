"""Statistics over learners: censored trials-to-target, percentiles, one-sided tests; the
regularity of a gait from its stride sequence."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import stats


def censored(trials_to_target: Sequence, limit: int) -> np.ndarray:
  """Trials to target with a learner that never reached it counted as limit + 1."""
  return np.asarray([limit + 1 if t is None else t for t in trials_to_target], np.float64)


def describe(trials_to_target: Sequence, limit: int, within: int | None = None) -> dict:
  """Success fraction, median and 90th percentile (censored), and optionally the fraction
  that reached the target within `within` trials."""
  c = censored(trials_to_target, limit)
  out = dict(n=len(c), limit=limit, success=float(np.mean(c <= limit)) if len(c) else float("nan"),
             median=float(np.median(c)), p90=float(np.percentile(c, 90)))
  if within is not None:
    out[f"within_{within}"] = float(np.mean((c <= within) & (c <= limit)))  # reached, and by trial `within`
  return out


def slower(a: Sequence, b: Sequence, limit: int) -> dict:
  """One-sided Mann–Whitney U test that learners `a` need more trials than learners `b`."""
  res = stats.mannwhitneyu(censored(a, limit), censored(b, limit), alternative="greater")
  return dict(test="Mann-Whitney U, one-sided (a slower than b), censored at limit + 1",
              U=float(res.statistic), p=float(res.pvalue), n_a=len(a), n_b=len(b), limit=limit)


GAIT_STRIDES = 24  # the last strides of a walk its gait is read from
MAX_PERIOD = 8  # the longest cycle looked for: 24 strides hold it twice over and more


def gait_regularity(action, speed, strides: int = GAIT_STRIDES, max_period: int = MAX_PERIOD,
                    speed_tol: float = 0.01) -> tuple[int | None, float | None]:
  """A walk's gait from its stride starts in order (the action taken, ẋ⁺ in m/s), over the last
  `strides`: (period, swing). The period is the smallest p ≤ `max_period` with every stride the
  same action as the one p before and its ẋ⁺ within `speed_tol`, 0 if none (irregular); the
  swing is the median stride-to-stride |ẋ⁺_k − ẋ⁺_k−1|. (None, None) with fewer strides."""
  a, v = (np.asarray(x, np.float64)[-strides:] for x in (action, speed))
  if len(a) < strides:
    return None, None
  swing = float(np.median(np.abs(np.diff(v))))
  for p in range(1, max_period + 1):
    if np.all(np.abs(a[p:] - a[:-p]) < 1e-6) and np.all(np.abs(v[p:] - v[:-p]) <= speed_tol):
      return p, swing
  return 0, swing


def gait_tally(records: Sequence[dict]) -> dict:
  """Over the records that measured a gait (`gait_period` not None): how many, how many of
  period 1, 2, a longer cycle (3 to MAX_PERIOD strides) or none, and their median swing."""
  got = [r for r in records if r.get("gait_period") is not None]
  periods = [r["gait_period"] for r in got]
  return dict(measured=len(got), period_1=periods.count(1), period_2=periods.count(2),
              longer_cycle=sum(p > 2 for p in periods), irregular=periods.count(0),
              speed_swing_median_mps=float(np.median([r["gait_speed_swing_mps"] for r in got])) if got else None)


def gait_line(tally: dict) -> str:
  """`gait_tally` in words, as train.py prints it and the report states it."""
  return (f"period-1 gait: {tally['period_1']} of {tally['measured']} learners; median stride-to-stride speed swing "
          f"{tally['speed_swing_median_mps']:.3f} m/s (period 2: {tally['period_2']}, a cycle of 3–{MAX_PERIOD} strides: "
          f"{tally['longer_cycle']}, none: {tally['irregular']})")


def frozen_cost(records: Sequence[dict], limit: int) -> dict:
  """Under the frozen target: trials to a walking snapshot (`describe`), the extra trials over
  the paper's count, how many stopped stalled, at the trial limit or still learning (a run
  stopped by its wall-time limit), and what it cost in simulated time per learner beside the
  part the paper's target would have cost."""
  ttf = [r["trials_to_frozen"] for r in records]
  open_ = [r for r in records if r["trials_to_frozen"] is None and not r["stalled"]]
  extra = [r["trials_to_frozen"] - r["trials_to_target"] for r in records if r["trials_to_frozen"] is not None]
  sim, paper = (np.asarray([r[k] for r in records], np.float64) for k in ("sim_s", "sim_s_to_target"))
  return dict(**describe(ttf, limit, within=90),
              extra_trials_median=float(np.median(extra)) if extra else None,
              extra_trials_mean=float(np.mean(extra)) if extra else None,
              stalled=sum(r["stalled"] for r in records),
              trial_limit=sum(r["trials_run"] >= r["max_trials"] for r in open_),
              still_learning=sum(r["trials_run"] < r["max_trials"] for r in open_),
              evaluation_rounds_median=float(np.median([r["evaluation_rounds"] for r in records])),
              sim_s_median=float(np.median(sim)), sim_s_max=float(sim.max()),
              paper_sim_s_median=float(np.median(paper)), paper_sim_s_max=float(paper.max()),
              sim_ratio=float(sim.max() / paper.max()))  # the longest learner sets a batch's simulated time


def frozen_line(f: dict) -> str:
  """`frozen_cost` in words, as train.py prints it and the report states it."""
  extra = "" if f["extra_trials_mean"] is None else (
      f"; {f['extra_trials_mean']:.2g} trials over the paper's count on average (median {f['extra_trials_median']:g})")
  return (f"frozen target: {f['success']:.0%} done, median {f['median']:g}  p90 {f['p90']:g} trials{extra}; "
          f"stalled {f['stalled']}, at the trial limit {f['trial_limit']}"
          + (f", still learning at the stop {f['still_learning']}" if f["still_learning"] else "")
          + "; simulated per learner median "
          f"{f['sim_s_median']:.0f} s, longest {f['sim_s_max']:.0f} s against {f['paper_sim_s_max']:.0f} s to the "
          f"paper's target ({f['sim_ratio']:.2g}×); evaluation rounds median {f['evaluation_rounds_median']:g}")


def cause_tally(names) -> dict:
  """How many walks ended by each cause (`rollout.cause_name`; walks that did not end left
  out), the most frequent first."""
  counts = {}
  for n in names:
    if n != "none":
      counts[n] = counts.get(n, 0) + 1
  return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def dominant_cause(tally: dict) -> tuple[str, float]:
  """(the most frequent cause, its share of the ended walks); ("none", 0.0) where none ended."""
  if not tally:
    return "none", 0.0
  name, n = next(iter(tally.items()))
  return name, n / sum(tally.values())


def half_fall(magnitudes, fractions) -> tuple[float | None, float | None]:
  """Where the fraction walking first falls to 0.5 going down and up from the magnitude nearest
  0, linearly interpolated between the magnitudes run: (below, above); None where it stays
  above 0.5 within the range (and both None where it is below 0.5 at the start)."""
  x, y = (np.asarray(v, np.float64) for v in (magnitudes, fractions))
  order = np.argsort(x)
  x, y = x[order], y[order]
  i0 = int(np.argmin(np.abs(x)))
  if y[i0] < 0.5:
    return None, None
  def walk(indices):
    prev = i0
    for i in indices:
      if y[i] < 0.5:
        t = (y[prev] - 0.5) / (y[prev] - y[i])
        return float(x[prev] + t * (x[i] - x[prev]))
      prev = i
    return None
  return walk(range(i0 - 1, -1, -1)), walk(range(i0 + 1, len(x)))
