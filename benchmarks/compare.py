"""Every learner on equal terms, side by side on one machine: the schedule limit, speed oracle, box centre and
random gaits, the agent of the `cpu` preset (its plain model, `ground.on=false`, which the records ran), SAC,
CrossQ and TQC at their sweep's best setting (`benchmarks/peers.py`), PPO at the library's and sheeprl's
DreamerV3, per body, each through the one evaluation protocol at the same env-step budget and evaluation cadence;
on the hard bodies the default-body agent zero-shot and adapted (`--init-from`).

  python benchmarks/compare.py [--quick] [--root runs/compare] [--seeds 5] [--variant-seeds 3]
                               [--iterations 120] [--bodies default,soft_body,...] [--engine auto|ray|serial]
                               [--address HOST:PORT] [--records docs/results/compare-equal] [--table-only]
                               [--methods limit,oracle,agent,sac,...]
Each trial fills a run directory under --root and leaves a small record (its eval summary, milestones
and evaluation curve) in --records, committed with the project: a rerun, in this clone or a fresh one,
reuses every record made by the same command on the same compiled body and runs only the missing
trials (a record from another preset, budget or body is rerun, and said so). Trials run on Ray where
it is installed (a cluster needs no shared filesystem: a trial's files come back through Ray), else
serially. Writes docs/results-compare-equal.md (the table, from the records), its JSON and figures of the
median evaluation time to goal against env steps with the seed spread. --quick: the smoke agent, SAC and
PPO at the library's settings, one seed. Prints, does not assert.
"""

import argparse
import os
import shutil
import sys

import numpy as np

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import rundir
from bench.common import RERUN_STALE_HELP, ROOT, command, fmt, repo_path, script, shipped_bodies
from bench.records import (
  WITHIN,
  code_note,
  milestone,
  reached,
  read_record,
  read_records,
  record_path,
  robust_cell,
  run_phase,
  seed_cells,
  seed_times,
  trial_minutes,
)
from bench.runner import Trial, python
from crawler_env.agent_view import WorldConfig, time_ratio
from crawler_env.stats import MEDIAN_NOTE, median_time
from pipeline import plots
from pipeline.config import make_config

HARD = ('stiff_body', 'soft_body', 'heavy_body', 'sticky_ground')
# Every learner's budget: 120 agent iterations of the cpu preset, 49,990 env steps (it trains 480 alone).
ITERATIONS = 120
# DreamerV3's budget in control steps: its size1m recipe took 2.8-3.0 s a gradient step here (one core beside a
# training trial, 2026-12-24), so the comparison's 50,000 (4,800 gradient steps at ratio 1.0, about 4 hours)
# would not fit a trial's 150 minutes; 25,000 (2,300 gradient steps, about 2 hours with its evaluations)
# does. The ratio is the authors'; the budget is cut, and DreamerV3 is set beside the others at equal env steps.
DREAMERV3_ENV_STEPS = 25_000
SEEDS, VARIANT_SEEDS = 5, 3  # per learner: on the default body, on each other body
LEARNERS = ('agent', 'adapt', 'sac', 'ppo', 'crossq', 'tqc', 'dreamerv3')  # evaluated during training
METHODS = ('limit', 'oracle', 'centre', 'random', 'agent', 'zeroshot', *LEARNERS[1:])
SB3_PEERS = ('sac', 'ppo', 'crossq', 'tqc')
RECORDS = 'docs/results/compare-equal'
CLOSE = 1.25  # the second milestone: the first evaluation within this ratio of the limit


def bodies(a):
  shipped = shipped_bodies()
  names = a.bodies.split(',') if a.bodies else (['default', 'soft_body'] if a.quick else ['default', *HARD])
  unknown = [n for n in names if n not in shipped]
  if unknown:
    raise SystemExit(f'error: unknown bodies {unknown}; shipped: {sorted(shipped)}')
  return {n: shipped[n] for n in names}


def peer_settings(a):
  """{peer: [--set NAME=VALUE, ...]}: the sweep's best setting of each swept peer (the library's for a quick
  comparison, and for PPO); one clear error where the sweep has not finished."""
  peers = script('peers')

  if a.quick:
    return {}
  best = peers.best_settings(getattr(a, 'peer_records', None) or peers.RECORDS)
  missing = [algo for algo in peers.SWEEP if algo not in best]
  if missing:
    raise SystemExit(f'error: the sweep has no records for {missing}: run `python benchmarks/peers.py` first')
  return {algo: [x for k, v in sets.items() for x in ('--set', f'{k}={v}')] for algo, sets in best.items()}


def plan(a):
  """Two phases of trials: phase 2 (zero-shot, adaptation) needs phase 1's default-body agents."""
  preset = 'smoke' if a.quick else 'cpu'
  n = a.iterations or (0 if a.quick else ITERATIONS)
  cfg = make_config(preset, [f'iterations={n}'] if n else [])
  run = cfg.run
  # The preset's own evaluation cadence and selection, which every peer gets too; the plain model, which the
  # committed records ran (the grounded block's run is `benchmarks/results.py`'s to make).
  agent_args = ['--preset', preset, f'iterations={run.iterations}', 'ground.on=false']
  budget = (run.prefill + run.iterations * run.env_steps_per_iter) * cfg.world.action_repeat
  every = run.eval_every * run.env_steps_per_iter * cfg.world.action_repeat
  eval_limit = run.eval_time_limit or cfg.world.time_limit
  # The final evaluation's episodes end where the agent's do (the world's limit): an argument only where
  # that is not the default 200 s, so the full comparison's commands, and its records, stay as they were.
  world_limit = (
    [] if cfg.world.time_limit == WorldConfig.time_limit else ['--final-time-limit', str(cfg.world.time_limit)]
  )
  cadence = ['--eval-every', str(budget if a.quick else every), '--eval-time-limit', str(eval_limit), *world_limit]
  sb3_args = ['--env-steps', str(budget), *cadence]
  dv3_args = ['--env-steps', str(min(budget, DREAMERV3_ENV_STEPS)), *cadence]
  oracle_evals = '24' if a.quick else '600'
  d = lambda *p: os.path.join(a.root, *p)
  gpu = getattr(a, 'dreamerv3_accelerator', 'cpu') == 'gpu'
  dv3 = ['--accelerator', 'gpu'] if gpu else []  # left out of the record's key: where, not what
  p1, p2 = [], []
  settings = peer_settings(a)
  # The smoke agent's limit budgets in --quick; named in full otherwise, so a limit record made by the one
  # receding search (before the limit was the best of several) is not reused.
  limit_args = (
    ['--candidates', '16', '--rounds', '2', '--restarts', '1', '--polish-evals', '40']
    if a.quick
    else ['--restarts', '3', '--polish-evals', '3000']
  )
  quick_evals = ['--evals', oracle_evals] if a.quick else []  # the oracle the fixed-gait baselines are put against
  quick_evals += world_limit
  for body, xml in bodies(a).items():
    xml = repo_path(xml)  # relative: a worker node runs in its own copy of the repository
    p1.append(
      Trial(
        f'limit/{body}',
        d('limit', body),
        python(
          '-m',
          'baselines.limit',
          '--xml',
          xml,
          '--logdir',
          '{run}',
          '--oracle-evals',
          oracle_evals,
          '--out',
          '{run}/schedule.json',
          *limit_args,
        ),
      )
    )
    p1.append(
      Trial(
        f'oracle/{body}',
        d('oracle', body),
        python('-m', 'baselines.oracle', '--xml', xml, '--logdir', '{run}', '--evals', oracle_evals),
      )
    )
    p1.append(
      Trial(
        f'centre/{body}',
        d('centre', body),
        python('-m', 'baselines.oracle', '--xml', xml, '--baseline', 'centre', '--logdir', '{run}', *quick_evals),
      )
    )
    for s in range(a.seeds if body == 'default' else a.variant_seeds):
      p1.append(
        Trial(
          f'random/{body}/{s}',
          d('random', body, f'seed{s}'),
          python(
            '-m',
            'baselines.oracle',
            '--xml',
            xml,
            '--baseline',
            'random',
            '--env-steps',
            str(budget),
            '--seed',
            str(s),
            '--logdir',
            '{run}',
            *quick_evals,
            *(['--eval-every', str(budget)] if a.quick else []),  # as SAC and PPO: one evaluation at the end
          ),
        )
      )
      p1.append(
        Trial(
          f'agent/{body}/{s}',
          d('agent', body, f'seed{s}'),
          python('train.py', '--logdir', '{run}', '--seed', str(s), '--xml', xml, *agent_args),
        )
      )
      for algo in ('sac', 'ppo') if a.quick else SB3_PEERS:
        cmd = ['-m', 'baselines.sb3', '--algo', algo, '--logdir', '{run}', '--xml', xml, '--seed', str(s)]
        cmd += [*sb3_args, *settings.get(algo, [])]
        p1.append(Trial(f'{algo}/{body}/{s}', d(algo, body, f'seed{s}'), python(*cmd)))
      if not a.quick:
        p1.append(
          Trial(
            f'dreamerv3/{body}/{s}',
            d('dreamerv3', body, f'seed{s}'),
            python('-m', 'baselines.dreamerv3', '--logdir', '{run}', '--xml', xml, '--seed', str(s), *dv3_args, *dv3),
            resumable=True,  # hours on a CPU: a stop loses only what came after its last checkpoint
            gpus=a.gpus_per_trial if gpu else 0.0,
          )
        )
      if body != 'default':
        src = dict(src=d('agent', 'default', f'seed{s}'))
        p2.append(
          Trial(
            f'zeroshot/{body}/{s}',
            d('zeroshot', body, f'seed{s}'),
            python('evaluate.py', '{in:src}', '--xml', xml, '--out', '{run}'),
            inputs=src,
          )
        )
        # An initialised agent needs only a replay long enough for one batch before it trains.
        p2.append(
          Trial(
            f'adapt/{body}/{s}',
            d('adapt', body, f'seed{s}'),
            python(
              'train.py',
              '--logdir',
              '{run}',
              '--seed',
              str(s),
              '--xml',
              xml,
              '--init-from',
              '{in:src}',
              *agent_args,
              f'prefill={cfg.learner.seq_len + 1}',
            ),
            inputs=src,
          )
        )
  if a.quick:  # the hard body gets its limit and the default agent zero-shot and adapted, no more
    p1 = [t for t in p1 if t.name.split('/')[1] == 'default' or t.name.startswith('limit/')]
  only = methods(a)
  if only is not None:  # a part of the comparison, e.g. the CPU's share while DreamerV3 waits for a GPU
    p1, p2 = [t for t in p1 if t.name.split('/')[0] in only], [t for t in p2 if t.name.split('/')[0] in only]
  return p1, p2, budget


def methods(a):
  """The --methods named (None: all); one clear error for a name the comparison does not have."""
  if not getattr(a, 'methods', None):
    return None
  names = a.methods.split(',')
  unknown = [n for n in names if n not in METHODS]
  if unknown:
    raise SystemExit(f'error: unknown methods {unknown}; the comparison has {list(METHODS)}')
  return set(names)


def collect(recs, method, body):
  """Per-seed records of one row of the table."""
  return [r for n, r in sorted(recs.items()) if n.split('/')[:2] == [method, body]]


def table(recs, names):
  rows = []
  for body in names:
    oracle, limit = collect(recs, 'oracle', body), collect(recs, 'limit', body)
    o = oracle[0]['eval']['time_to_goal_s'] if oracle else None
    lim = limit[0]['eval']['time_to_goal_s'] if limit else None  # the comparison's own limit trial
    for m in METHODS:
      runs = collect(recs, m, body)
      if not runs:
        continue
      near = [r['progress'].get('first_near_oracle') for r in runs]
      within = [milestone(r, lim, WITHIN) for r in runs]
      close = [milestone(r, lim, CLOSE) for r in runs]
      learner = m in LEARNERS
      rows.append(
        dict(
          method=m,
          body=body,
          **seed_cells(runs, o, lim),
          env_steps_to_near_oracle=reached(near, 'env_steps'),
          seeds_near_oracle=sum(bool(n) for n in near) if learner else None,
          env_steps_to_within_limit=reached(within, 'env_steps'),
          seeds_within_limit=sum(bool(n) for n in within) if learner else None,
          wall_s_to_within_limit=reached(within, 'wall_s'),
          env_steps_to_close_to_limit=reached(close, 'env_steps'),
          seeds_close_to_limit=sum(bool(n) for n in close) if learner else None,
          grad_steps_per_s=median_time([r['progress'].get('grad_steps_per_s') for r in runs]),
          seeds_on_gpu=sum(r['eval'].get('accelerator') == 'gpu' for r in runs),
        )
      )
  return rows


def at_steps(recs, names, steps):
  """Rows of the learners at equal env steps: per seed, the last evaluation during training at or before
  `steps` (its curve; none there: a failure), the median over seeds with failures last, and / limit."""
  rows = []
  for body in names:
    limit = collect(recs, 'limit', body)
    lim = limit[0]['eval']['time_to_goal_s'] if limit else None
    for m in LEARNERS:
      times = []
      for r in collect(recs, m, body):
        c = r.get('curve') or {}
        seen = [t for x, t in zip(c.get('env_steps', []), c.get('time_to_goal_s', [])) if x <= steps]
        times.append(seen[-1] if seen else None)
      if times:
        med = median_time(times)
        rows.append(
          dict(
            method=m,
            body=body,
            seeds=len(times),
            time_to_goal_s=med,
            seed_times_s=times,
            limit_ratio=time_ratio(med, lim),
          )
        )
  return rows


def cost(recs):
  """The comparison's price in trial time, from its records."""
  total, side_by_side, untimed = trial_minutes(recs)
  return (
    f'Trial time: {total:.0f} min over {len(recs) - untimed} timed records, {side_by_side:.0f} min two side by side '
    'on 2 cores (one thread each)' + (f'; {untimed} records carry no time.' if untimed else '.')
  )


def on_gpu(row):
  """The method cell's note for seeds trained on a GPU (their wall-clock is not this machine's)."""
  n = row.get('seeds_on_gpu')
  return f' (GPU: {n}/{row["seeds"]} seeds)' if n else ''


def write(rows, recs, out_md, figdir, root, budget, argv, names, missing=(), records=RECORDS):
  lines = [
    '| method | body | median time to goal (s) | seeds (s) | / oracle | / limit | seeds reaching goal | robust (s) | '
    f'env steps to <= {WITHIN}x limit (seeds there) | wall-clock to it (s) | env steps to <= {CLOSE}x limit | '
    'grad steps / s |',
    '|' + '---|' * 12,
  ]
  steps_cell = lambda r, n, key: '–' if r[n] is None else f'{fmt(r[key], 0)} ({r[n]}/{r["seeds"]})'
  for r in rows:
    within = steps_cell(r, 'seeds_within_limit', 'env_steps_to_within_limit')
    close = steps_cell(r, 'seeds_close_to_limit', 'env_steps_to_close_to_limit')
    seeds = seed_times(r['seed_times_s']) if r['seeds'] > 1 else ''
    lines.append(
      f'| {r["method"]}{on_gpu(r)} | {r["body"]} | {fmt(r["time_to_goal_s"]) if r["time_to_goal_s"] else "fails"} | '
      f'{seeds} | {fmt(r["oracle_ratio"])} | {fmt(r["limit_ratio"])} | {r["seeds_reaching"]}/{r["seeds"]} | '
      f'{robust_cell(r)} | '
      f'{within} | {fmt(r["wall_s_to_within_limit"], 0)} | {close} | {fmt(r["grad_steps_per_s"])} |'
    )
  text = '\n'.join(lines)
  rel = os.path.relpath(figdir, os.path.dirname(out_md))
  note = code_note(recs.values(), page=out_md)
  dv3 = sorted({n.split('/')[1] for n in recs if n.startswith('dreamerv3/')}, key=names.index)
  equal = ''
  if dv3:
    steps = min(budget, DREAMERV3_ENV_STEPS)
    head = '| method | body | seeds | median time to goal (s) | seeds (s) | / limit |\n|---|---|---|---|---|---|\n'
    body = '\n'.join(
      f'| {r["method"]} | {r["body"]} | {r["seeds"]} | {fmt(r["time_to_goal_s"]) if r["time_to_goal_s"] else "fails"} '
      f'| {seed_times(r["seed_times_s"])} | {fmt(r["limit_ratio"])} |'
      for r in at_steps(recs, dv3, steps)
    )
    equal = (
      f'\n\n## At equal env steps: {steps:,}\n\nDreamerV3 trains for {steps:,} control steps, not {budget:,}: at '
      "sheeprl's CPU cost one trial of the full budget does not fit in a session (docs/baselines.md). Here every "
      "learner on its bodies at that many: each seed's last evaluation during training at or before it (the "
      'evaluations of the curves above, not the final held-out ones; none by then counts as a failure), the '
      'median over seeds.\n\n' + head + body
    )
  with open(out_md, 'w') as f:
    f.write(
      '# Comparison table\n\nMade by `' + command('benchmarks/compare.py', argv) + '` from the trial records '
      f'in `{records}/` (each made on this 2-core machine unless its row names a GPU; a record is reused while '
      f'its command and body are unchanged). Env-step budget per learning trial: {budget:,} control steps '
      '(the box centre needs none; random gaits spend the same budget one 20 s episode each). '
      + MEDIAN_NOTE
      + " Time to goal from each trial's final "
      'deterministic evaluation (for the agent the median over its 20 sensor-noise seeds; noisy sensors, 200 s); '
      '"/ oracle" divides by the speed oracle (best fixed gait, clean sensors), "/ limit" by the schedule limit '
      "(best gait schedule at the agent's interface, clean sensors; docs/baselines.md); "
      f'"env steps to <= {WITHIN}x limit" (and <= {CLOSE}x) is the median over the seeds of the env steps at the '
      'first evaluation within that ratio, a seed that never got there ranked last ("–": the median seed never '
      'did; the JSON also has it for <= 1.25x the oracle); "robust" is the median of the seeds\' robustness '
      'figures (the same held-out seeds from a randomised start with the training process noise on; "–": '
      'records made before it); zero-shot '
      'trials do not train.\n\n'
      + text
      + equal
      + f'\n\n{cost(recs)}'
      + (f' Trials still to run: {", ".join(missing)}.' if missing else '')
      + (f'\n\n{note}' if note else '')
      + f'\n\nFigures: `{rel}/`. JSON: `{os.path.basename(out_md)[:-3]}.json`.\n'
    )
  rundir.write_json(os.path.dirname(os.path.abspath(out_md)), os.path.basename(out_md)[:-3] + '.json', rows)
  as_curve = lambda r: (
    np.array(r['curve']['env_steps'], float),
    np.array([np.nan if v is None else v for v in r['curve']['time_to_goal_s']], float),
  )
  for body in names:
    curves, oracle, limit = {}, collect(recs, 'oracle', body), collect(recs, 'limit', body)
    for m in LEARNERS:
      c = [as_curve(r) for r in collect(recs, m, body)]
      if any(len(x) for x, _ in c):
        curves[m] = c
    if curves:
      plots.eval_curves(
        os.path.join(figdir, f'eval_time_{body}.png'),
        curves,
        oracle[0]['eval']['time_to_goal_s'] if oracle else None,
        title=body,
        limit_s=limit[0]['eval']['time_to_goal_s'] if limit else None,
      )
  agents = sorted(
    (r for r in collect(recs, 'agent', 'default') if r['eval']['reached_goal']),
    key=lambda r: r['eval']['time_to_goal_s'],
  )
  if agents:
    name = agents[(len(agents) - 1) // 2]['name']
    src = os.path.join(root, *name.split('/')[:2], f'seed{name.split("/")[2]}', 'locomotion.png')
    if os.path.isfile(src):
      shutil.copy(src, os.path.join(figdir, 'locomotion_median_run.png'))
  return text


def whole(a):
  """The whole comparison a part run belongs to: every method and body at the comparison's seed counts (in a
  part run --seeds and --variant-seeds select seeds, as --methods and --bodies select rows)."""
  n = 1 if a.quick else None
  return argparse.Namespace(
    **dict(vars(a), methods=None, bodies=None, seeds=n or SEEDS, variant_seeds=n or VARIANT_SEEDS)
  )


def table_argv(argv, part=True):
  """The command that writes the same page and runs nothing: argv without what runs trials and, for a part
  run, without what selects them."""
  flags = ('--engine', '--address', '--cpus-per-trial', '--dreamerv3-accelerator', '--gpus-per-trial')
  if part:
    flags += ('--methods', '--bodies', '--seeds', '--variant-seeds')
  out, skip = [], False
  for x in argv:
    if skip:
      skip = False
    elif x in flags:
      skip = True
    elif not x.startswith(tuple(f + '=' for f in flags) + ('--table-only',)):
      out.append(x)
  return [*out, '--table-only']


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument(
    '--quick', action='store_true', help='tiny budgets, one seed; a hard body gets its limit, zero-shot, adapted'
  )
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'compare'))
  p.add_argument('--records', help=f'trial records (default {RECORDS}; with --quick ROOT/records)')
  p.add_argument('--seeds', type=int, default=SEEDS)
  p.add_argument('--variant-seeds', type=int, default=VARIANT_SEEDS)
  p.add_argument(
    '--iterations',
    type=int,
    default=0,
    help=f"agent iterations, which set every learner's env steps (default {ITERATIONS}; --quick: the smoke preset's)",
  )
  p.add_argument('--bodies', help='comma-separated body names (default: default and the hard bodies)')
  p.add_argument(
    '--methods',
    help=f'comma-separated rows to run (default all: {",".join(METHODS)}); the table shows every record',
  )
  p.add_argument('--engine', default='auto', choices=['auto', 'ray', 'serial'])
  p.add_argument('--address', help='Ray cluster address (default: a local Ray)')
  # One thread per trial: two trials side by side on two cores do 1.5x the work of one on both.
  p.add_argument('--cpus-per-trial', type=int, default=1)
  p.add_argument(
    '--dreamerv3-accelerator',
    default='cpu',
    choices=['cpu', 'gpu'],
    help='where DreamerV3 trains (its records are the same trials either way and say where; default cpu)',
  )
  p.add_argument('--gpus-per-trial', type=float, default=1.0, help="on Ray, a GPU DreamerV3 trial's share of a GPU")
  p.add_argument('--out', help='the page (default docs/results-compare-equal.md)')
  p.add_argument(
    '--table-only',
    action='store_true',
    help='write the table from the usable records and run nothing (a comparison in progress)',
  )
  p.add_argument('--rerun-stale', action='store_true', help=RERUN_STALE_HELP)
  a = p.parse_args(argv)
  if a.quick:
    a.seeds = a.variant_seeds = 1
  records = a.records or (os.path.join(a.root, 'records') if a.quick else os.path.join(ROOT, RECORDS))
  a.out = a.out or os.path.join(ROOT, 'docs', 'results-compare-equal.md')
  p1, p2, budget = plan(a)
  # The page shows every trial's record, whichever --methods, --bodies and seeds this call runs: a part run
  # writes the whole comparison's table (what --table-only would), so it never drops another part's rows.
  part = bool(a.methods or a.bodies)
  full = whole(a)
  every = plan(full) if part else (p1, p2, budget)
  figdir = os.path.join(os.path.dirname(os.path.abspath(a.out)), 'figures', 'compare-equal')
  shown = os.path.relpath(records, ROOT) if os.path.abspath(records).startswith(ROOT + os.sep) else records
  os.makedirs(figdir, exist_ok=True)
  names = list(bodies(full))
  page_argv = table_argv(argv, part) if part or a.table_only else argv

  def write_page():
    trials = every[0] + every[1]
    recs = read_records(records, trials)
    missing = [t.name for t in trials if t.name not in recs]
    print(f'records {len(recs)} of {len(trials)} trials; missing: {", ".join(missing) or "none"}', flush=True)
    print(write(table(recs, names), recs, a.out, figdir, a.root, budget, page_argv, names, missing, shown))

  if a.table_only:
    write_page()
    return
  # An adaptation or zero-shot trial still to run needs its source agent's checkpoint on this disk.
  need = {
    t.inputs['src']
    for t in p2
    if read_record(records, t) is None and not os.path.isfile(os.path.join(t.inputs['src'], rundir.CHECKPOINT))
  }
  ran = {t.run_dir for t in p1}
  lost = sorted(src for src in need if src not in ran)
  if lost:
    raise SystemExit(f'error: zero-shot and adapted trials need the agents of {lost}; add agent to --methods')
  for t in p1:
    path = record_path(records, t.name)
    if t.run_dir in need and os.path.isfile(path):
      print(f'rerun   {t.name}: a phase-2 trial needs its checkpoint, which only its record survived', flush=True)
      os.remove(path)
  try:
    recs = run_phase(p1, records, a.engine, a.address, a.cpus_per_trial, rerun_stale=a.rerun_stale)
    recs.update(run_phase(p2, records, a.engine, a.address, a.cpus_per_trial, rerun_stale=a.rerun_stale))
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  if part:
    write_page()
  else:
    print(write(table(recs, names), recs, a.out, figdir, a.root, budget, argv, names, records=shown))


if __name__ == '__main__':
  main()
