"""The paper's results (§VI) reproduced by one command, and the report that states them.

  python -m mjxbiped.report run --out results/paper                      # every experiment
  python -m mjxbiped.report render results/paper                         # REPORT.md again

`run` runs each experiment's train.py preset in its own process (one folder per experiment,
named after it), one after another, and records each command, its process wall time and the
commit in `runs.json`. `render` writes `REPORT.md` from the folders alone (their
`config.json`, `stats.json`, `summary.json` and `runs.json`), so the same folders give the
same report byte for byte. Trials to target are censored at the trial limit + 1, as in the
runs' own `stats.json`.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import pathlib
import shlex
import subprocess
import sys
import time
from typing import Callable

import numpy as np

from mjxbiped import results, stats

ROOT = pathlib.Path(__file__).resolve().parent.parent
RUNS = "runs.json"


@dataclasses.dataclass(frozen=True)
class Experiment:
  """One result of the paper: the preset that reproduces it, what the paper shows and the
  criterion we hold our seeds to (`check(runs)` → (met, what we found), None: none)."""

  name: str
  preset: str
  options: tuple[str, ...]
  where: str  # the paper's section and figure
  paper: str
  criterion: str
  check: Callable[[dict], tuple[bool, str]] | None = None


def _conditions(run: dict) -> dict:
  return run["stats"]["conditions"]


def _ttt(run: dict, cond: dict | None = None) -> list:
  ks = set(cond["learners"]) if cond else None
  return [r["trials_to_target"] for r in run["summary"] if ks is None or r["learner"] in ks]


def _median_within(run: dict, most: int) -> tuple[bool, str]:
  """Whether the (censored) median is a trial count ≤ `most` that learners reached."""
  c = next(iter(_conditions(run).values()))
  return c["median"] <= min(most, run["limit"]), f"median {c['median']:g} trials, {c['success']:.0%} reached 100 s"


def _check_s1(runs):
  return _median_within(runs["s1"], 16)


def _check_limp(runs):
  limit = runs["s1_limp"]["limit"]
  if runs["s1"]["limit"] != limit:
    return False, "the two runs' trial limits differ"
  t = stats.slower(_ttt(runs["s1_limp"]), _ttt(runs["s1"]), limit)
  return t["p"] < 0.01, f"one-sided Mann–Whitney U = {t['U']:g}, p = {t['p']:.2g}"


def _check_sweep(runs):
  cs = _conditions(runs["s1_swing_sweep"]).values()
  worst = min(cs, key=lambda c: c["within_90"])
  return worst["within_90"] >= 0.95, (f"worst T_s {worst['condition']['swing_time']:g} s: "
                                      f"{worst['within_90']:.1%} within 90 trials")


def _check_s2(runs):
  cs = list(_conditions(runs["s2"]).values())
  ratio = max(c["median"] for c in cs) / min(c["median"] for c in cs)
  ok = all(c["success"] >= 0.9 for c in cs) and ratio <= 2
  return ok, ", ".join(f"{c['condition']['robot']} {c['success']:.0%}" for c in cs) + f"; medians {ratio:.2f}× apart"


def _check_s3(runs):
  return _median_within(runs["s3_m2"], 20)


EXPERIMENTS = (
    Experiment("s1", "s1", (), "§VI.A, Fig. 5", "S1, Spring Flamingo, stance-ankle control, T_s 0.3 s: 100 s of "
               "walking at trial 16", "median trials to 100 s ≤ 16", _check_s1),
    Experiment("s1_limp", "s1_limp", (), "§VI.A, Fig. 5", "the same with a limp stance ankle: clearly slower",
               "slower than `s1`: one-sided Mann–Whitney U, p < 0.01", _check_limp),
    Experiment("s1_swing_sweep", "s1_swing_sweep", (), "§VI.A, Fig. 7", "S1 from standstill at T_s 0.2, 0.3, 0.4, "
               "0.5 s: in the worst case 100 s within 90 trials", "≥ 95 % of learners within 90 trials, every T_s",
               _check_sweep),
    Experiment("s2", "s2_sf", ("--robot", "spring_flamingo,m2"), "§VI.B, Fig. 8", "S2 on Spring Flamingo and M2: "
               "comparable learning speed", "≥ 90 % reach 100 s per robot; medians within 2×", _check_s2),
    Experiment("s3_m2", "s3_m2", (), "§VI.C, Fig. 12", "S3 (myopic reward, eq. 7) on M2: 100 s within 20 trials",
               "median trials to 100 s ≤ 20", _check_s3),
    Experiment("robustness_grid", "robustness_grid", (), "beyond the paper",
               "S1 learned from scratch on every variant of a link mass × length grid (×0.7–1.3, ×0.85–1.15), "
               "both robots", "none: a map of where learning works"),
    Experiment("robustness_grid_scaled", "robustness_grid", ("--gain-law", "scaled"), "beyond the paper",
               "the same grid with each variant's gains and LIP coefficients carried to its mass and lengths "
               "(docs/modelling.md)", "none: a map of where learning works"),
    Experiment("s1_pushed", "s1_pushed", (), "beyond the paper",
               "S1 trained under a 4 N s forward push in every trial (its robustness: results/robustness)",
               "none: what training under a push costs"),
)
BY_NAME = {e.name: e for e in EXPERIMENTS}


def parse_only(text: str | None) -> list[Experiment]:
  if not text:
    return list(EXPERIMENTS)
  names = [n.strip() for n in text.split(",")]
  unknown = [n for n in names if n not in BY_NAME]
  if unknown or not names:
    raise ValueError(f"--only: unknown experiment(s) {', '.join(unknown)}; known: {', '.join(BY_NAME)}")
  return [BY_NAME[n] for n in names]


def commit() -> str:
  try:
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.strip()
  except (OSError, subprocess.CalledProcessError):
    return "unknown (not a git checkout)"
  return head.stdout.strip() + (" (with uncommitted changes)" if dirty else "")


# ---------------------------------------------------------------- run

def run(out: pathlib.Path, experiments, first_seed: int, extra: list[str], overwrite: bool, commit_id: str | None):
  """Runs each experiment's preset into out/NAME, recording it in out/runs.json."""
  done = [e.name for e in experiments if (out / e.name / "summary.json").exists()]
  if done and not overwrite:
    raise ValueError(f"{out} already holds {', '.join(done)}; pass --overwrite to run them again, or another --out")
  out.mkdir(parents=True, exist_ok=True)
  out = out.resolve()  # train.py runs in the repository's root
  shown = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out  # as the commands are recorded
  log = json.loads((out / RUNS).read_text()) if (out / RUNS).exists() else {}
  commit_id = commit_id or commit()  # the code the runs start from
  for e in experiments:
    cmd = ["train.py", "--preset", e.preset, *e.options, "--first-seed", str(first_seed), "--out",
           str(shown / e.name), *(["--overwrite"] if overwrite else []), *extra]
    print("$ python " + shlex.join(cmd), flush=True)
    started = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, *cmd], cwd=ROOT)
    wall = time.perf_counter() - t0
    if proc.returncode:
      raise SystemExit(f"report: {e.name} failed (exit {proc.returncode}); the runs before it are in {out}")
    log[e.name] = dict(command="python " + shlex.join([c for c in cmd if c != "--overwrite"]), process_wall_s=wall,
                       started=started, commit=commit_id)
    results.write_json(out / RUNS, log)
  render(out)


# ---------------------------------------------------------------- render

def load(folder: pathlib.Path) -> dict:
  cfg = json.loads((folder / "config.json").read_text())
  return dict(config=cfg, stats=json.loads((folder / "stats.json").read_text()),
              summary=json.loads((folder / "summary.json").read_text()), limit=cfg["learn"]["max_trials"])


def _fmt(x, spec="g"):
  return "–" if x is None or (isinstance(x, float) and np.isnan(x)) else format(x, spec)


def _gait(recs):
  """Median speed, hip height and step length of the learners' last (successful) trials."""
  ok = [r for r in recs if r["success"]]
  med = lambda k: float(np.median([r[k] for r in ok])) if ok else None
  return med("mean_speed_mps"), med("mean_hip_height_m"), med("mean_step_length_m")


def _condition_table(run: dict) -> list[str]:
  frozen = any("frozen_success" in r for r in run["summary"])
  head = ["condition", "learners", "reached 100 s", "within 90", "median", "p90"]
  head += ["frozen policy walks"] if frozen else []
  head += ["speed (m/s)", "hip height (m)", "step (m)"]
  lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
  for label, c in run["stats"]["conditions"].items():
    recs = [r for r in run["summary"] if r["learner"] in set(c["learners"])]
    row = [label, str(c["n"]), f"{c['success']:.1%}", f"{c['within_90']:.1%}", _fmt(c["median"]), _fmt(c["p90"])]
    if frozen:
      row.append(f"{np.mean([bool(r.get('frozen_success')) for r in recs]):.1%}")
    row += [_fmt(v, ".3f") for v in _gait(recs)]
    lines.append("| " + " | ".join(row) + " |")
  return lines


def _gait_regularity(run: dict) -> str:
  """The line on the gaits of the run's frozen policies (`stats.gait_tally`)."""
  if not any("gait_period" in r for r in run["summary"]):
    return "Gait regularity: not measured (the run's summary predates it)."
  t = stats.gait_tally(run["summary"])
  if not t["measured"]:
    return "Gait regularity: no frozen policy walked 100 s."
  return (f"Gait of the frozen policies that walk 100 s (their last {stats.GAIT_STRIDES} strides): "
          f"{stats.gait_line(t)}.")


def _seeds(run: dict) -> str:
  s = run["config"]["seeds"]
  return f"{s[0]}–{s[-1]}" if len(s) > 1 else str(s[0])


def render(out: pathlib.Path) -> pathlib.Path:
  """Writes out/REPORT.md from the experiment folders found in `out`."""
  log = json.loads((out / RUNS).read_text()) if (out / RUNS).exists() else {}
  runs = {e.name: load(out / e.name) for e in EXPERIMENTS if (out / e.name / "summary.json").exists()}
  if not runs:
    raise ValueError(f"{out} holds no experiment folder ({', '.join(BY_NAME)})")
  lines = ["# Chew & Pratt, *Dynamic Bipedal Walking Assisted by Learning*, §VI, over many seeds", "",
           f"Made by `python -m mjxbiped.report run --out {out.name} ...` (commands below); this page by "
           f"`python -m mjxbiped.report render {out.name}`. The paper shows one learning run per experiment; each "
           "row here is every seed of a batch. A learner's seed shifts its CMAC's tiling offsets. Trials to 100 s "
           "are censored at the trial limit + 1 (a learner that never reached it counts as limit + 1); the gait "
           "columns are medians over the learners' last, 100 s trials.", "",
           "| experiment | paper | criterion | ours | met |", "|---|---|---|---|---|"]
  for e in EXPERIMENTS:
    if e.name not in runs:
      lines.append(f"| {e.name} ({e.where}) | {e.paper} | {e.criterion} | not run | – |")
      continue
    needs = {"s1_limp": ("s1", "s1_limp")}.get(e.name, (e.name,))
    if e.check is None:
      got, met = "see below", "–"
    elif all(n in runs for n in needs):
      ok, got = e.check(runs)
      met = "yes" if ok else "**no**"
    else:
      got, met = "needs " + ", ".join(n for n in needs if n not in runs), "–"
    lines.append(f"| [{e.name}](#{e.name}) ({e.where}) | {e.paper} | {e.criterion} | {got} | {met} |")
  gaits = [(n, label, c) for n in ("s2", "s3_m2") if n in runs for label, c in _conditions(runs[n]).items()]
  if gaits:
    got = "; ".join(f"{n} {label}: " + ", ".join(_fmt(v, ".3f") for v in _gait(
        [r for r in runs[n]["summary"] if r["learner"] in set(c["learners"])])) for n, label, c in gaits)
    lines.append("| gait after learning (§VI.B–C, Figs. 10, 13) | mean speed close to the desired 0.7 m/s, hip height "
                 f"near the desired (SF 0.74 m, M2 0.84 m) | speed (m/s), hip height (m), step length (m), medians | {got} | – |")
  walls = {}
  for n in runs:
    if n in log:
      dev = runs[n]["config"]["device"]
      walls[dev] = walls.get(dev, 0.0) + log[n]["process_wall_s"]
  if walls:
    lines += ["", "Process wall of the runs, start-up and compiles included: " + "; ".join(
        f"{w / 60:.1f} min on {dev} ({', '.join(n for n in runs if n in log and runs[n]['config']['device'] == dev)})"
        for dev, w in walls.items()) + "."]
  lines.append("")
  for e in EXPERIMENTS:
    if e.name not in runs:
      continue
    r = runs[e.name]
    cfg, info = r["config"], r["stats"]["run"]
    meta = log.get(e.name, {})
    lines += [f"## {e.name}", "", f"{e.where}. Paper: {e.paper}. Seeds {_seeds(r)}, ≤ {r['limit']} trials per "
              f"learner, implementation {cfg['learn']['implementation']}.", ""]
    lines += _condition_table(r)
    lines += ["", _gait_regularity(r), ""]
    if e.name == "s1_limp" and "s1" in runs:
      lines += [f"Against `s1`: {_check_limp(runs)[1]}.", ""]
    figures = sorted(p.name for p in (out / e.name).glob("*.png"))
    lines += ["Figures: " + ", ".join(f"[{p}]({e.name}/{p})" for p in figures) + ".", ""]
    lines += [f"- command: `{meta.get('command', 'python train.py --preset ' + e.preset)}`",
              f"- device: {cfg['device']}; " + ", ".join(f"{k} {v}" for k, v in cfg["versions"].items()),
              f"- wall: {_fmt(meta.get('process_wall_s'), '.0f')} s process, {info['wall_s']:.0f} s learning"
              f" ({info.get('compile_s', 0):.0f} s of it waiting on compiles); {info['total_physics_steps']:.3g} "
              "physics steps",
              f"- commit {meta.get('commit', 'unknown')}, started {meta.get('started', 'unknown')}", ""]
    if "frozen_walk" in info:  # added to an earlier run from its checkpoint (scripts/frozen_gait.py)
      f = info["frozen_walk"]
      lines[-1:-1] = [f"- frozen walk and gait: added from the checkpoint by `{f['command']}` on {f['device']}, {f['date']}"]
    if info.get("stopped_early"):
      lines[-1:-1] = [f"- stopped at its wall-time limit with {info['learners'] - info['done']} learner(s) not done "
                      "(counted as not reached)"]
  path = out / "REPORT.md"
  path.write_text("\n".join(lines).rstrip() + "\n")
  return path


def main(argv=None):
  ap = argparse.ArgumentParser(prog="python -m mjxbiped.report", description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = ap.add_subparsers(dest="cmd", required=True)
  r = sub.add_parser("run", help="run the experiments, then render")
  r.add_argument("--out", type=pathlib.Path, required=True)
  r.add_argument("--first-seed", type=int, default=60000,
                 help="first seed of every experiment (default 60000: seeds no search or check has used)")
  r.add_argument("--only", default=None, help=f"comma list of experiments (default all: {', '.join(BY_NAME)})")
  r.add_argument("--overwrite", action="store_true", help="run again experiments already in --out")
  r.add_argument("--commit", default=None, help="the commit to record (default: git's HEAD, if a checkout)")
  d = sub.add_parser("render", help="write DIR/REPORT.md from the experiment folders in DIR")
  d.add_argument("dir", type=pathlib.Path)
  args, extra = ap.parse_known_args(argv)
  try:
    if args.cmd == "render":
      if extra:
        raise ValueError(f"render takes only the folder; unexpected {' '.join(extra)}")
      print("->", render(args.dir))
    else:
      # Everything after the known options goes to every train.py run (e.g. --num-seeds 8 for a quick look).
      for bad in ("--preset", "--out", "--first-seed", "--overwrite", "--resume"):
        if bad in extra:
          raise ValueError(f"{bad} is the report's to set")
      run(args.out, parse_only(args.only), args.first_seed, extra, args.overwrite, args.commit)
  except ValueError as e:
    sys.exit(f"report: error: {e}")


if __name__ == "__main__":
  main()
