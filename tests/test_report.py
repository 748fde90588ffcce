"""The paper's report: rendered from run folders alone, byte for byte; its criteria; bad input
refused before anything runs."""

import json
import pathlib
import shutil

import pytest

from mjxbiped import report, stats

FIXTURE = pathlib.Path(__file__).parent / "fixtures" / "report" / "paper"  # `report run --only s1,s1_limp`, 2 seeds


@pytest.fixture
def copy(tmp_path):
  out = tmp_path / "paper"
  shutil.copytree(FIXTURE, out)
  return out


def test_render_reproduces_the_report(copy):
  (copy / "REPORT.md").unlink()
  report.render(copy)
  assert (copy / "REPORT.md").read_bytes() == (FIXTURE / "REPORT.md").read_bytes()


def test_report_states_the_runs(copy):
  text = report.render(copy).read_text()
  runs = {n: report.load(copy / n) for n in ("s1", "s1_limp")}
  t = stats.slower(report._ttt(runs["s1_limp"]), report._ttt(runs["s1"]), runs["s1"]["limit"])
  assert f"U = {t['U']:g}, p = {t['p']:.2g}" in text
  log = json.loads((copy / "runs.json").read_text())
  for n, run in runs.items():
    assert f"`{log[n]['command']}`" in text and log[n]["commit"] in text
    reached = sum(r["success"] for r in run["summary"]) / len(run["summary"])
    assert f"| {len(run['summary'])} | {reached:.1%} |" in text
  for e in report.EXPERIMENTS[2:]:
    assert f"| {e.name} ({e.where}) |" in text and "not run" in text


def run_of(conditions, limit=100, summary=()):
  return dict(stats=dict(conditions=conditions), limit=limit, summary=list(summary))


def cond(**kw):
  return dict(dict(success=1.0, median=10.0, within_90=1.0, condition=dict(robot="m2", swing_time=0.3)), **kw)


def test_criteria():
  assert report._check_s1(dict(s1=run_of({"a": cond(median=16.0)})))[0]
  assert not report._check_s1(dict(s1=run_of({"a": cond(median=17.0)})))[0]
  assert not report._check_s1(dict(s1=run_of({"a": cond(median=11.0, success=0.0)}, limit=10)))[0]  # censored
  assert not report._check_s3(dict(s3_m2=run_of({"a": cond(median=21.0)})))[0]
  sweep = {f"T{i}": cond(within_90=w, condition=dict(swing_time=t)) for i, (t, w) in enumerate([(0.2, 1.0), (0.5, 0.94)])}
  ok, got = report._check_sweep(dict(s1_swing_sweep=run_of(sweep)))
  assert not ok and "T_s 0.5 s: 94.0%" in got
  s2 = lambda m2, sf, succ=1.0: dict(s2=run_of({"m2": cond(median=m2), "sf": cond(median=sf, success=succ)}))
  assert report._check_s2(s2(30.0, 60.0))[0] and not report._check_s2(s2(30.0, 61.0))[0]
  assert not report._check_s2(s2(30.0, 40.0, succ=0.89))[0]
  limp = lambda a, b: dict(s1=run_of({}, limit=10, summary=[dict(trials_to_target=t) for t in a]),
                           s1_limp=run_of({}, limit=10, summary=[dict(trials_to_target=t) for t in b]))
  assert report._check_limp(limp([1, 2, 2, 3, 1, 2], [None] * 6))[0]
  assert not report._check_limp(limp([1, 2, 2, 3, 1, 2], [2, 1, 3, 2, 2, 1]))[0]


@pytest.mark.parametrize("argv, message", [
    (["run", "--out", "X", "--only", "s1,nope"], "unknown experiment"),
    (["run", "--out", "X", "--preset", "s1"], "--preset is the report's"),
    (["render", "X", "--first-seed", "3"], "render takes only the folder"),
])
def test_bad_input_refused(tmp_path, argv, message, capsys):
  argv = [str(tmp_path / a) if a == "X" else a for a in argv]
  with pytest.raises(SystemExit) as e:
    report.main(argv)
  assert message in str(e.value)
  assert not (tmp_path / "X").exists()


def test_existing_runs_kept(copy):
  before = (copy / "s1" / "summary.json").read_bytes()
  with pytest.raises(SystemExit, match="already holds s1"):
    report.main(["run", "--out", str(copy), "--only", "s1"])
  assert (copy / "s1" / "summary.json").read_bytes() == before
  with pytest.raises(SystemExit, match="no experiment folder"):
    report.main(["render", str(copy / "s1")])


def test_committed_report_renders_from_its_folders(tmp_path):
  """results/paper/REPORT.md is what its run folders say."""
  paper = pathlib.Path(__file__).parent.parent / "results" / "paper"
  out = tmp_path / "paper"
  shutil.copytree(paper, out, ignore=shutil.ignore_patterns("checkpoints"))
  report.render(out)
  assert (out / "REPORT.md").read_bytes() == (paper / "REPORT.md").read_bytes()
