"""The model-free peers' sweep on the default body: 3 settings each of SAC, CrossQ and TQC at the comparison's
budget, measured by the one protocol, so that the comparison runs each peer at its best setting.

  python benchmarks/peers.py [--seeds 1] [--algos sac,crossq,tqc] [--root runs/peers]
                             [--records docs/results/peers] [--out docs/results-peers.md]
                             [--engine auto|ray|serial] [--table-only]
The settings (`SWEEP`): the library's defaults (batch 256, one gradient step per agent step; every peer here
starts learning after 200 agent steps); the agent's
update ratio (5 gradient steps every 8 agent steps, batch 512: the agent's 25 gradient steps of 16 x 32
transitions per 40 agent steps, in gradient steps and transitions per env step); and a high update ratio
(4 gradient steps per agent step, batch 256, as sample-efficient off-policy learners use). Every trial:
the comparison's 49,990 control steps on `crawler_env/CrawlerGait-v0`, an evaluation every 2,500 (20 s
episodes, as the agent's `cpu` preset evaluates), the best snapshot's 20 held-out episodes of 200 s.
Records are kept and reused as the comparison's are. Prints, does not assert.
"""

import argparse
import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import ROOT, command, fmt, repo_path, shipped_bodies, trial_parser
from bench.records import (
  limit_of,
  milestone,
  reached,
  read_records,
  robust_cell,
  run_phase,
  seed_cells,
  seed_times,
  write_page,
)
from bench.runner import Trial, python

BUDGET, EVERY, EVAL_LIMIT = 49_990, 2_500, 20.0
RECORDS = os.path.join(ROOT, 'docs', 'results', 'peers')
AGENT_RATIO = dict(train_freq=8, gradient_steps=5, batch_size=512)
SWEEP = dict(
  sac=dict(defaults=dict(batch_size=256), agent_ratio=AGENT_RATIO, utd4=dict(gradient_steps=4, batch_size=256)),
  crossq=dict(defaults=dict(), agent_ratio=AGENT_RATIO, utd4=dict(gradient_steps=4, batch_size=256)),
  tqc=dict(defaults=dict(), agent_ratio=AGENT_RATIO, utd4=dict(gradient_steps=4, batch_size=256)),
)


def plan(a):
  """One trial per (algo, setting, seed) on the default body."""
  xml = repo_path(shipped_bodies()['default'])
  trials = []
  for algo in a.algos.split(','):
    if algo not in SWEEP:
      raise SystemExit(f'error: unknown peer {algo!r}; swept: {sorted(SWEEP)}')
    for name, settings in SWEEP[algo].items():
      sets = [x for k, v in settings.items() for x in ('--set', f'{k}={v}')]
      for s in range(a.seeds):
        trials.append(
          Trial(
            f'{algo}/{name}/{s}',
            os.path.join(a.root, algo, name, f'seed{s}'),
            python(
              '-m',
              'baselines.sb3',
              '--algo',
              algo,
              '--logdir',
              '{run}',
              '--xml',
              xml,
              '--seed',
              str(s),
              '--env-steps',
              str(BUDGET),
              '--eval-every',
              str(EVERY),
              '--eval-time-limit',
              str(EVAL_LIMIT),
              *sets,
            ),
          )
        )
  return trials


def table(recs, trials):
  """One row per (algo, setting) with at least one record."""
  rows, seen = [], []
  for t in trials:
    key = tuple(t.name.split('/')[:2])
    if key not in seen:
      seen.append(key)
  for algo, name in seen:
    runs = [r for n, r in sorted(recs.items()) if tuple(n.split('/')[:2]) == (algo, name)]
    if not runs:
      continue
    lim = limit_of(runs[0])
    within = [milestone(r, lim) for r in runs]
    row = dict(algo=algo, setting=name, settings=SWEEP[algo][name], **seed_cells(runs, limit_s=lim))
    row.update(env_steps_to_1_5x=reached(within, 'env_steps'), wall_s_to_1_5x=reached(within, 'wall_s'))
    rows.append(row)
  return rows


def best_settings(records=RECORDS, seeds=1):
  """{peer: its best setting's constructor arguments} over the peers whose every setting has records:
  the lowest median time to goal (a failure ranks last), then the fewest env steps to 1.5x the limit."""
  a = argparse.Namespace(algos=','.join(SWEEP), root=os.path.join(ROOT, 'runs', 'peers'), seeds=seeds)
  trials = plan(a)
  rows = table(read_records(records, trials), trials)
  out = {}
  for algo in SWEEP:
    mine = [r for r in rows if r['algo'] == algo]
    if len(mine) < len(SWEEP[algo]):
      continue
    inf = float('inf')
    key = lambda r: (r['time_to_goal_s'] or inf, r['env_steps_to_1_5x'] or inf)
    out[algo] = SWEEP[algo][min(mine, key=key)['setting']]
  return out


def write(rows, recs, out, argv):
  head = ['peer', 'setting', 'median (s)', 'seeds (s)', '/ limit', 'robust (s)', 'env steps to 1.5x', 'wall-clock']
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  for r in rows:
    med = fmt(r['time_to_goal_s']) if r['time_to_goal_s'] else 'fails'
    settings = ', '.join(f'{k}={v}' for k, v in r['settings'].items()) or "the library's"
    lines.append(
      f'| {r["algo"]} | {r["setting"]} ({settings}) | {med} | {seed_times(r["seed_times_s"])} | '
      f'{fmt(r["limit_ratio"])} | {robust_cell(r)} | {fmt(r["env_steps_to_1_5x"], 0)} | {fmt(r["wall_s_to_1_5x"], 0)} |'
    )
  text = '\n'.join(lines)
  heading = (
    "# The peers' sweep on the default body\n\nMade by `" + command('benchmarks/peers.py', argv) + '` from the '
    'records in `docs/results/peers/` (this 2-core machine, one thread per trial). Each trial: 49,990 control '
    "steps, the one protocol's evaluations every 2,500 (5 selection seeds, 20 near the best), the figure its "
    'best snapshot\'s 20 held-out episodes (200 s); "/ limit" divides by the schedule limit.'
  )
  write_page(out, heading, text, rows, recs)
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = trial_parser(__doc__, 'peers', seeds=1, records=RECORDS)
  p.add_argument('--algos', default=','.join(SWEEP))
  a = p.parse_args(argv)
  trials = plan(a)
  try:
    if not a.table_only:
      run_phase(trials, a.records, a.engine, a.address, a.cpus_per_trial, method='peer', rerun_stale=a.rerun_stale)
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  recs = read_records(a.records, trials)
  print(write(table(recs, trials), recs, a.out, argv))


if __name__ == '__main__':
  main()
