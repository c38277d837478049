"""The README's main command as a new user runs it: a fresh clone, a fresh venv, an empty reference cache.

  python benchmarks/readme.py [--records docs/results/readme] [--out docs/results-readme.md] [--keep DIR]
                              [--figures docs/figures/readme] [--table-only]
Clones the committed HEAD into a temporary directory, runs the README's quickstart line (the one that
trains a gait) verbatim there, its install part and its training part timed apart, and writes a record
named by the commit: the wall-clock of each part, profile.json's breakdown (references, training,
final evaluation), eval.json's median, spread and ratio to the limit, and this machine's raw physics
rate (`mj_step`s per second) so that a slow day shows as one, and eval.json's `latent`: whether the model is
grounded, s1's distance from the centre of mass and the open-loop centre-of-mass forecast's error at 1 and 2 s.
Targets (issues 24, 54): <= 10 minutes from `pip install` to eval.json, median <= 1.15x the limit, p90 <= 1.2x the
median; grounded, s1 within 1 cm. The run's FIGURES (forecast.png, the README's figure of the latent) are copied
to --figures. The page --out is a table of every record (rebuilt alone by --table-only). Prints, does not assert.
"""

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import mujoco

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import crawler_env
import rundir
from bench.common import ROOT, cm, fmt
from bench.records import code_note, latent_at
from crawler_env.agent_view import time_ratio
from pipeline import references
from pipeline.config import make_config

TRAIN_MARK = 'python train.py'
FIGURES = ('forecast.png',)  # the run's figures the README shows
# eval.json's `latent` figures a record keeps: (record field, path in `latent`).
LATENT = (
  ('s1_fit_residual_m', ('com_residual_m',)),
  ('s1_error_m', ('com_filter_error_m',)),
  ('forecast_com_1s_m', ('forecast_com_error_m', '1')),
  ('forecast_com_2s_m', ('forecast_com_error_m', '2')),
)


def readme_command(path=os.path.join(ROOT, 'README.md')):
  """The README's quickstart line that trains a gait, split into (install part, training part)."""
  with open(path) as f:
    lines = [ln.strip() for ln in f if TRAIN_MARK in ln and 'pip install' in ln]
  if len(lines) != 1:
    raise SystemExit(f'error: expected one README line that installs and runs {TRAIN_MARK}, found {len(lines)}')
  parts = lines[0].split(' && ')
  i = next(i for i, p in enumerate(parts) if TRAIN_MARK in p)
  return ' && '.join(parts[:i]), ' && '.join(parts[i:]), lines[0]


def physics_rate(seconds=2.0):
  """Raw mj_step calls per second on the default body (this machine's speed, for the record)."""
  env = crawler_env.load(sensor_noise=False)
  m, d = env.physics.model.ptr, env.physics.data.ptr
  n, t0 = 0, time.perf_counter()
  while time.perf_counter() - t0 < seconds:
    for _ in range(1000):
      mujoco.mj_step(m, d)
    n += 1000
  return n / (time.perf_counter() - t0)


def latent_figures(ev):
  """{grounded, and each LATENT field} from eval.json (None where the run measured none)."""
  return dict(grounded=latent_at(ev, 'grounded'), **{field: latent_at(ev, *path) for field, path in LATENT})


def _timed(cmd, cwd, env, log):
  t = time.perf_counter()
  with open(log, 'a') as f:
    subprocess.run(['bash', '-c', cmd], cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT, check=True)
  return time.perf_counter() - t


def table(records, page=None):
  """The page: one row per record, oldest first, and its Code: line (`bench.records.code_note`)."""
  recs = []
  for path in sorted(glob.glob(os.path.join(records, '*.json'))):
    with open(path) as f:
      recs.append(json.load(f))
  recs.sort(key=lambda r: r.get('made', ''))
  now = references.limit_s(make_config('cpu'), compute=False)  # every record is the default body's cpu run
  head = (
    "# The README's main command from a fresh clone\n\n"
    'Made by `python benchmarks/readme.py --table-only` from the records in `docs/results/readme/` (each made by '
    '`python benchmarks/readme.py` on this 2-core machine with nothing else running: a clone of the commit, a new '
    'venv, an empty reference cache, the README line verbatim). "install" is the line up to `train.py`; '
    '"references" the speed oracle and schedule limit (searched, or read from `baselines/shipped/`); the times '
    'to goal are the 20 held-out noise seeds of the final evaluation; "mj_step/s" is this machine\'s raw physics '
    'rate when the record was made (a slow day shows as a low one); "/ limit" divides by the limit the run '
    f'measured against, "/ limit now" by the current one ({fmt(now)} s, the best of several searches, '
    '`docs/results-limits.md`); "grounded" and the centimetres are eval.json\'s `latent` (s1 fit: the RMS '
    'residual of the affine fit of the centre of mass on the filtered s1; forecast: the open-loop centre-of-mass '
    'error 1 and 2 s after a posterior at 0.5 s; "–" where a record predates them). Targets: <= 10 min in all, '
    '<= 1.15x the limit, p90 <= 1.2x the median; grounded, s1 fit <= 1 cm.\n\n'
    '| commit | made | total (min) | install (s) | references (s) | training (s) | final evaluation (s) | median (s) '
    '| / limit | / limit now | p90 / median | mj_step/s | grounded | s1 fit (cm) | forecast 1 / 2 s (cm) |\n'
    '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n'
  )
  rows = []
  for r in recs:
    p, med = r['profile'], r['time_to_goal_s']
    rows.append(
      f'| {r["commit"][:7]} | {r.get("made", "–")} | {fmt(r["total_s"] / 60, 1)} | {fmt(r["install_s"], 0)} '
      f'| {fmt(p["references_s"], 0)} | {fmt(p["training_total_s"] - p["references_s"], 0)} '
      f'| {fmt(p["final_evaluation_total_s"], 0)} | {fmt(med)} | {fmt(r["limit_ratio"])} | {fmt(time_ratio(med, now))} '
      f'| {fmt(r["time_to_goal_p90_s"] / med if med else None)} | {fmt(r["mj_steps_per_s"], 0)} '
      f'| {"–" if r.get("grounded") is None else str(r["grounded"]).lower()} | {cm(r.get("s1_fit_residual_m"))} '
      f'| {cm(r.get("forecast_com_1s_m"))} / {cm(r.get("forecast_com_2s_m"))} |'
    )
  note = code_note(recs, page=page)
  return head + '\n'.join(rows) + '\n' + (f'\n{note}\n' if note else '')


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--records', default=os.path.join(ROOT, 'docs', 'results', 'readme'))
  p.add_argument('--out', default=os.path.join(ROOT, 'docs', 'results-readme.md'))
  p.add_argument('--figures', default=os.path.join(ROOT, 'docs', 'figures', 'readme'))
  p.add_argument('--keep', help='clone into this directory and keep it (default: a temporary one, removed)')
  p.add_argument('--table-only', action='store_true', help='rebuild --out from the records, run nothing')
  a = p.parse_args(argv)
  if a.table_only:
    with open(a.out, 'w') as f:
      f.write(table(a.records, a.out))
    return
  commit = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=ROOT, capture_output=True, text=True, check=True).stdout
  commit = commit.strip()
  install, training, line = readme_command()
  work = a.keep or tempfile.mkdtemp(prefix='crawler-readme-')
  clone = os.path.join(work, 'soft-crawler')
  subprocess.run(['git', 'clone', '-q', ROOT, clone], check=True)
  subprocess.run(['git', 'checkout', '-q', commit], cwd=clone, check=True)
  env = {k: v for k, v in os.environ.items() if k not in ('VIRTUAL_ENV', 'PYTHONPATH')}
  env['PATH'] = os.pathsep.join(p for p in env['PATH'].split(os.pathsep) if '.venv' not in p)
  env['CRAWLER_CACHE'] = os.path.join(work, 'empty-cache')  # a new user has searched for nothing yet
  rate = physics_rate()
  log = os.path.join(work, 'readme.log')
  install_s = _timed(install, clone, env, log)
  train_s = _timed(f'. .venv/bin/activate && {training}', clone, env, log)
  run = os.path.join(clone, 'runs', 'crawl')
  ev, prof = rundir.read_json(run, rundir.EVAL), rundir.read_json(run, 'profile.json')
  times = [e['time_to_goal_s'] for e in ev['all_episodes']]
  rec = dict(
    name=f'readme/{commit[:12]}',
    commit=commit,
    made=time.strftime('%Y-%m-%d %H:%M'),
    command=line,
    install_s=install_s,
    train_command_s=train_s,
    total_s=install_s + train_s,
    profile={k: prof[k] for k in ('references_s', 'training_total_s', 'final_evaluation_total_s', 'total_s')},
    time_to_goal_s=ev['time_to_goal_s'],
    time_to_goal_p10_s=ev['time_to_goal_p10_s'],
    time_to_goal_p90_s=ev['time_to_goal_p90_s'],
    limit_time_to_goal_s=ev['limit_time_to_goal_s'],
    limit_ratio=ev['limit_ratio'],
    episode_times_s=times,
    mj_steps_per_s=rate,
    **latent_figures(ev),
  )
  os.makedirs(a.figures, exist_ok=True)
  for name in FIGURES:
    shutil.copyfile(os.path.join(run, name), os.path.join(a.figures, name))
  os.makedirs(a.records, exist_ok=True)
  rundir.write_json(a.records, commit[:12] + '.json', rec)
  if not a.keep:
    shutil.rmtree(work, ignore_errors=True)
  with open(a.out, 'w') as f:
    f.write(table(a.records, a.out))
  p90 = rec['time_to_goal_p90_s'] / rec['time_to_goal_s'] if rec['time_to_goal_s'] else None
  print(
    json.dumps(
      dict(
        total_min=fmt(rec['total_s'] / 60),
        install_s=fmt(install_s, 0),
        references_s=fmt(prof['references_s'], 0),
        training_s=fmt(prof['training_total_s'], 0),
        limit_ratio=fmt(rec['limit_ratio']),
        p90_over_median=fmt(p90),
        mj_steps_per_s=fmt(rate, 0),
        grounded=rec['grounded'],
        s1_fit_cm=cm(rec['s1_fit_residual_m']),
        forecast_1s_cm=cm(rec['forecast_com_1s_m']),
        forecast_2s_cm=cm(rec['forecast_com_2s_m']),
      ),
      indent=2,
    )
  )


if __name__ == '__main__':
  main()
