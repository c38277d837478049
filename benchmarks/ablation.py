"""Where the paper's ~14 s comes from: the `literal` agent against the project's, one switch at a time.

  python benchmarks/ablation.py [--seeds 3] [--root runs/ablation] [--engine auto|ray|serial]
                                [--cpus-per-trial 1] [--out docs/results-ablation.md] [--quick]
                                [--records docs/results/ablation] [--only default/literal,...]
Every row trains with the `cpu` preset's networks and budget of gradient steps (60 x 25) and env
steps (26,000 control steps: agent steps per iteration and prefill scale with the action repeat), so
that only the interface switches differ. Rows: `literal` (action repeat 1, absolute gait phase, GRU
fed u, latent exactly (s1, w1, s2, w2), the paper's KL direction); one switch each from it towards
the project's preset; the project's preset; one switch each from the project's back to literal. On the
default body, and literal against project on easy_grip. Each finished trial leaves a small record in
--records (docs/results/ablation/, committed), and a rerun, here or in a fresh clone, runs only the
trials without a usable record (as benchmarks/compare.py does), so the ablation can be completed over
several sittings. The table, from
the records, goes to --out and its JSON beside it. Prints, does not assert.
"""

import argparse
import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import RERUN_STALE_HELP, ROOT, command, fmt, repo_path, shipped_bodies
from bench.records import (
  WITHIN,
  limit_of,
  milestone,
  reached,
  read_records,
  run_phase,
  seed_cells,
  seed_times,
  write_page,
)
from bench.runner import Trial, python
from crawler_env.stats import MEDIAN_NOTE, median_time
from pipeline.config import make_config

LITERAL = dict(action_repeat=1, gait_phase='absolute', free_latent=0, model_input='force', kl='paper')
PROJECT = dict(action_repeat=10, gait_phase='continuous', free_latent=12, model_input='action', kl='dreamer')
ROWS = {
  'literal': {},
  'literal + action repeat 10': dict(action_repeat=10),
  'literal + continuous phase': dict(gait_phase='continuous'),
  'literal + 12 free latent dims': dict(free_latent=12),
  'literal + GRU fed a': dict(model_input='action'),
  'literal + DreamerV3 KL': dict(kl='dreamer'),
  'project (cpu preset)': PROJECT,
  # One switch back from the project's to literal: which of its switches the project's result rests on.
  'project with absolute phase': dict(PROJECT, gait_phase='absolute'),
  'project with 0 free latent dims': dict(PROJECT, free_latent=0),
  'project with GRU fed u': dict(PROJECT, model_input='force'),
  'project with paper KL': dict(PROJECT, kl='paper'),
}
EASY_ROWS = ('literal', 'project (cpu preset)')


# The cpu preset as the ablation was made with (commit d369e6c's): 60 iterations, training episodes that end
# at the goal, no selection seeds, the paper's entropy scale and a uniform prefill, and no grounded block.
CPU60 = [
  'ground.on=false',
  'iterations=60',
  'model_input=action',
  'train_goal=0.0',
  'train_time_limit=20.0',
  'eval_time_limit=0.0',
  'select_episodes=0',
  'entropy=0.0001',
  'prefill_gaits=uniform',
]


def overrides(row, quick=False):
  """The row's field=value list: the ablation's base, literal switches, the row's switch, budget in control
  steps."""
  base = ['ground.on=false'] if quick else CPU60  # the plain model's switches: no grounded block
  cfg = make_config('smoke' if quick else 'cpu', base)
  sw = dict(LITERAL, **ROWS[row])
  k = sw['action_repeat']
  # The cpu preset counts agent steps of 10 control steps; keep its control-step budget at any repeat.
  per_iter = cfg.run.env_steps_per_iter * cfg.world.action_repeat // k
  prefill = max(cfg.run.prefill * cfg.world.action_repeat // k, cfg.learner.seq_len + 1)
  return (
    base
    + [f'{f}={v}' for f, v in sw.items()]
    + [
      f'env_steps_per_iter={per_iter}',
      f'prefill={prefill}',
      f'eval_every={2 if quick else 30}',
    ]
  )


def plan(a, only=None):
  trials = []
  shipped = shipped_bodies()
  for body, rows in (('default', list(ROWS)), ('easy_grip', list(EASY_ROWS))):
    for row in rows:
      if only and f'{body}/{_slug(row)}' not in only:
        continue
      for s in range(a.seeds):
        d = os.path.join(a.root, body, _slug(row), f'seed{s}')
        trials.append(
          Trial(
            f'{body}/{_slug(row)}/{s}',
            d,
            python(
              'train.py',
              '--logdir',
              '{run}',
              '--preset',
              'smoke' if a.quick else 'cpu',
              '--seed',
              str(s),
              '--xml',
              repo_path(shipped[body]),
              *overrides(row, a.quick),
            ),
          )
        )
  return trials


def _slug(row):
  return row.replace(' + ', '+').replace(' ', '_').replace('(', '').replace(')', '')


def table(recs, seeds):
  """One row per (body, switch) with at least one record, from {trial name: record}."""
  rows = []
  for body, names in (('default', list(ROWS)), ('easy_grip', list(EASY_ROWS))):
    for row in names:
      runs = [recs[n] for n in (f'{body}/{_slug(row)}/{s}' for s in range(seeds)) if n in recs]
      if not runs:
        continue
      o = runs[0]['progress'].get('oracle_time_to_goal_s')
      lim = limit_of(runs[0])
      near = [milestone(r, lim, WITHIN) for r in runs]
      rows.append(
        dict(
          body=body,
          row=row,
          **seed_cells(runs, o, lim),
          env_steps=median_time([r['progress']['counters']['env_steps'] for r in runs]),
          wall_s=median_time([r['progress']['counters']['wall_s'] for r in runs]),
          env_steps_to_within_limit=reached(near, 'env_steps'),
          seeds_within_limit=sum(bool(n) for n in near),
        )
      )
  return rows


def write(rows, recs, out, argv):
  lines = [
    '| body | agent | median time to goal (s) | seeds (s) | / oracle | / limit | seeds reaching | env steps | '
    f'wall-clock (s) | env steps to <= {WITHIN}x limit (seeds) |',
    '|' + '---|' * 10,
  ]
  for r in rows:
    lines.append(
      f'| {r["body"]} | {r["row"]} | {fmt(r["time_to_goal_s"]) if r["time_to_goal_s"] else "fails"} | '
      f'{seed_times(r["seed_times_s"])} | {fmt(r["oracle_ratio"])} | {fmt(r["limit_ratio"])} | '
      f'{r["seeds_reaching"]}/{r["seeds"]} | '
      f'{fmt(r["env_steps"], 0)} | {fmt(r["wall_s"], 0)} | '
      f'{fmt(r["env_steps_to_within_limit"], 0)} ({r["seeds_within_limit"]}) |'
    )
  text = '\n'.join(lines)
  write_page(
    out,
    "# Ablation: the literal agent against the project's\n\nMade by `"
    + command('benchmarks/ablation.py', argv)
    + '` from the trial records in `docs/results/ablation/` (each made on this 2-core machine, one thread '
    'per trial, two side by side; a record is reused while its command, config and body are unchanged). '
    'Time to goal of the final evaluation (the median over its 20 sensor-noise seeds; noisy sensors, '
    '200 s). ' + MEDIAN_NOTE + ' "/ oracle" divides by the speed oracle of the body, "/ limit" by its schedule '
    'limit at the row\'s interface (action repeat, phase); "env steps to <= 1.5x limit" is the median over '
    'the seeds of the env steps at the first evaluation within that ratio, a seed that never got there '
    'ranked last ("–": the median seed never did), with the number of seeds that got there.',
    text,
    rows,
    recs,
  )
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--seeds', type=int, default=3)
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'ablation'))
  p.add_argument('--records', help='trial records (default docs/results/ablation; with --quick ROOT/records)')
  p.add_argument('--engine', default='auto', choices=['auto', 'ray', 'serial'])
  p.add_argument('--address')
  p.add_argument('--cpus-per-trial', type=int, default=1)
  p.add_argument('--quick', action='store_true', help='smoke-size networks and budget: minutes, for tests')
  p.add_argument('--only', help='comma-separated body/row names (e.g. default/literal) to run; the table shows all')
  p.add_argument('--out', default=os.path.join(ROOT, 'docs', 'results-ablation.md'))
  p.add_argument('--table-only', action='store_true', help='write the page from the records, run nothing')
  p.add_argument('--rerun-stale', action='store_true', help=RERUN_STALE_HELP)
  a = p.parse_args(argv)
  records = a.records or (
    os.path.join(a.root, 'records') if a.quick else os.path.join(ROOT, 'docs', 'results', 'ablation')
  )
  only = set(a.only.split(',')) if a.only else None
  try:
    recs = {}
    if not a.table_only:
      recs = run_phase(
        plan(a, only), records, a.engine, a.address, a.cpus_per_trial, method='agent', rerun_stale=a.rerun_stale
      )
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  # The table shows every row with records, also those --only left out.
  recs = dict(read_records(records, [t for t in plan(a) if t.name not in recs]), **recs)
  print(write(table(recs, a.seeds), recs, a.out, argv))


if __name__ == '__main__':
  main()
