"""The regularity of a gait from its stride sequence (actions and ẋ⁺ per stride start), on
synthetic sequences, and the ring of a frozen walk's last strides read back in order."""

import numpy as np
import pytest

from mjxbiped import replay, stats

N = 40  # strides of a sequence; the gait is read from the last stats.GAIT_STRIDES


def periodic(actions, speeds, jitter=0.0, seed=0):
  """N strides repeating `actions` and `speeds` (each its own cycle), ẋ⁺ jittered uniformly."""
  rng = np.random.default_rng(seed)
  return np.resize(np.asarray(actions, float), N), np.resize(np.asarray(speeds, float), N) + jitter * rng.uniform(-1, 1, N)


def test_a_steady_cycle_is_period_1():
  # One action, ẋ⁺ within a few mm/s (as an MJX walk gives it): period 1, swing that small.
  period, swing = stats.gait_regularity(*periodic([0.13], [0.71], jitter=0.003))
  assert period == 1 and swing < 0.006


def test_alternating_strides_are_period_2():
  # The default run's learner 0: x_ha^f 0.20 / 0.02 m, ẋ⁺ 1.0 / 0.72 m/s stride by stride.
  assert stats.gait_regularity(*periodic([0.20, 0.02], [1.0004, 0.7228], jitter=0.001)) == (2, pytest.approx(0.278, abs=0.003))


def test_a_longer_cycle_has_its_period():
  # Results/paper/s1's learner 0 in its walking trial: a cycle of four strides.
  period, swing = stats.gait_regularity(*periodic([0.2, 0.01, 0.19, 0.1], [0.96, 0.71, 0.77, 0.60]))
  assert period == 4 and swing == pytest.approx(0.17)  # the steps 0.25, 0.06, 0.17, 0.36 m/s, 6 or 5 times each


def test_a_sequence_without_a_short_period_is_irregular():
  rng = np.random.default_rng(1)
  a, v = rng.choice(np.linspace(0, 0.2, 21), N), rng.uniform(0.5, 1.0, N)
  period, swing = stats.gait_regularity(a, v)
  assert period == 0 and swing == pytest.approx(np.median(np.abs(np.diff(v[-stats.GAIT_STRIDES:]))))


def test_the_period_needs_both_the_action_and_the_speed_to_repeat():
  a, v = periodic([0.13], [0.6, 0.8])  # one action, ẋ⁺ alternating by 0.2 m/s: period 2, not 1
  assert stats.gait_regularity(a, v)[0] == 2
  a, v = periodic([0.12, 0.13], [0.71])  # ẋ⁺ steady, the action alternating
  assert stats.gait_regularity(a, v)[0] == 2
  a, v = periodic([0.13], [0.71])
  v[-1] += 0.02  # the last stride off by more than the tolerance
  assert stats.gait_regularity(a, v)[0] == 0


def test_too_few_strides_measure_nothing():
  a, v = periodic([0.13], [0.71])
  assert stats.gait_regularity(a[:stats.GAIT_STRIDES - 1], v[:stats.GAIT_STRIDES - 1]) == (None, None)


def test_tally_and_its_line():
  recs = [dict(gait_period=p, gait_speed_swing_mps=s) for p, s in [(1, 0.001), (2, 0.3), (1, 0.002), (4, 0.2), (0, 0.1)]]
  recs.append(dict(gait_period=None, gait_speed_swing_mps=None))  # fell
  t = stats.gait_tally(recs)
  assert t == dict(measured=5, period_1=2, period_2=1, longer_cycle=1, irregular=1, speed_swing_median_mps=0.1)
  assert stats.gait_line(t) == ("period-1 gait: 2 of 5 learners; median stride-to-stride speed swing 0.100 m/s "
                                "(period 2: 1, a cycle of 3–8 strides: 1, none: 1)")
  assert stats.gait_tally(recs[-1:])["speed_swing_median_mps"] is None


def test_the_ring_of_last_strides_reads_back_in_order():
  kept = replay.KEPT_STRIDES
  def ring(n):
    action, speed = np.full(kept, np.nan), np.full(kept, np.nan)
    for j in range(n):  # stride j in slot j % kept, as the walk writes it
      action[j % kept], speed[j % kept] = j, 10 + j
    return replay.Strides(action[None], speed[None], np.asarray([n]))
  a, v = replay.last_strides(ring(kept + 8), 0)
  np.testing.assert_array_equal(a, np.arange(8, kept + 8))
  np.testing.assert_array_equal(v, 10 + a)
  a, _ = replay.last_strides(ring(5), 0)
  np.testing.assert_array_equal(a, np.arange(5))


def test_half_fall_interpolates_from_the_undisturbed_magnitude_outwards():
  from mjxbiped import stats as st
  assert st.half_fall([0, 2, 4, 6], [1.0, 0.9, 0.4, 0.0]) == (None, pytest.approx(2 + 0.4 / 0.5 * 2))
  assert st.half_fall([-4, -2, 0, 2, 4], [0.0, 0.6, 1.0, 1.0, 0.2]) == (pytest.approx(-2 - 0.1 / 0.6 * 2),
                                                                       pytest.approx(2 + 0.5 / 0.8 * 2))
  assert st.half_fall([0, 1], [0.3, 0.0]) == (None, None)  # fallen already without the disturbance
