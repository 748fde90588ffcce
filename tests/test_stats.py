"""The frozen target's cost figures from per-learner records, as train.py prints them."""

from mjxbiped import stats


def record(ttt, ttf, run, stalled=False, sim=100.0, to_target=50.0):
  return dict(trials_to_target=ttt, trials_to_frozen=ttf, trials_run=run, max_trials=100, stalled=stalled,
              evaluation_rounds=1, sim_s=sim, sim_s_to_target=to_target)


def test_learners_not_done_are_told_apart_by_why():
  records = [record(5, 7, 7), record(9, None, 40, stalled=True), record(None, None, 100), record(30, None, 31, sim=300.0)]
  f = stats.frozen_cost(records, 100)
  # A run stopped by its wall-time limit leaves learners with trials to go: not at the trial limit.
  assert (f["stalled"], f["trial_limit"], f["still_learning"]) == (1, 1, 1)
  assert f["extra_trials_mean"] == 2 and f["sim_ratio"] == 300.0 / 50.0
  line = stats.frozen_line(f)
  assert "stalled 1, at the trial limit 1, still learning at the stop 1;" in line
  assert "still learning" not in stats.frozen_line(stats.frozen_cost(records[:3], 100))
