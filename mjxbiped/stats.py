"""Statistics over learners: censored trials-to-target, percentiles, one-sided tests."""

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
