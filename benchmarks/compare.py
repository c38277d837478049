"""Side by side: oracle gait, the agent (from scratch, zero-shot, adapted), SAC and PPO, per body.

  python benchmarks/compare.py [--quick] [--root runs/compare] [--seeds 5] [--variant-seeds 5]
                               [--iterations 60] [--engine auto|ray|serial] [--address ADDR]
Runs (or reuses: finished trials are skipped) ordinary run directories under --root, then writes
docs/results-compare.md (the table) and figures beside it. Prints, does not assert.
"""

import argparse
import csv
import json
import os
import shutil
import sys

import numpy as np

import crawler_env
from agent import plots, run_dir
from baselines.sweep import Trial, python, run_trials
from train import make_config

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bodies(quick):
  out = {'default': crawler_env.DEFAULT_XML}
  out.update(crawler_env.variants())
  return dict(list(out.items())[:2]) if quick else out


def plan(a):
  """Two phases of trials: phase 2 (zero-shot, adaptation) needs phase 1's default-body agents."""
  preset = 'smoke' if a.quick else 'cpu'
  cfg = make_config(preset, [f'iterations={a.iterations}'] if a.iterations else [])
  run = cfg.run
  agent_args = ['--preset', preset, 'eval_every=1', f'iterations={run.iterations}']
  budget = (run.prefill + run.iterations * run.env_steps_per_iter) * cfg.world.action_repeat
  sb3_args = ['--env-steps', str(budget), '--eval-every', str(budget if a.quick else budget // 10),
              '--eval-time-limit', str(cfg.world.time_limit)]
  oracle_evals = '24' if a.quick else '400'
  d = lambda *p: os.path.join(a.root, *p)
  p1, p2 = [], []
  for body, xml in bodies(a.quick).items():
    p1.append(Trial(f'oracle/{body}', d('oracle', body), python('-m', 'baselines.oracle', '--xml', xml,
                                                                '--logdir', d('oracle', body), '--evals', oracle_evals)))
    seeds = range(a.seeds if body == 'default' else a.variant_seeds)
    for s in seeds:
      run = d('agent', body, f'seed{s}')
      p1.append(Trial(f'agent/{body}/{s}', run, python('train.py', '--logdir', run, '--seed', str(s), '--xml', xml,
                                                       *agent_args)))
      if body == 'default' or a.sb3_on_variants:
        for algo in ('sac', 'ppo'):
          run = d(algo, body, f'seed{s}')
          p1.append(Trial(f'{algo}/{body}/{s}', run, python('-m', 'baselines.sb3', '--algo', algo, '--logdir', run,
                                                            '--xml', xml, '--seed', str(s), *sb3_args)))
      if body != 'default':
        src = d('agent', 'default', f'seed{s}')
        run = d('zeroshot', body, f'seed{s}')
        p2.append(Trial(f'zeroshot/{body}/{s}', run, python('evaluate.py', src, '--xml', xml, '--out', run)))
        run = d('adapt', body, f'seed{s}')
        # An initialised agent needs only a replay long enough for one batch before it trains.
        p2.append(Trial(f'adapt/{body}/{s}', run, python('train.py', '--logdir', run, '--seed', str(s), '--xml', xml,
                                                         '--init-from', src, *agent_args,
                                                         f'prefill={cfg.learner.seq_len + 1}')))
  return p1, p2, budget


def _json(path):
  return run_dir.read_json(os.path.dirname(path), os.path.basename(path))


def collect(root, method, body):
  """Per-seed (eval, progress) for one row of the table."""
  base = os.path.join(root, method, body)
  if not os.path.isdir(base):
    return []
  out = []
  for name in sorted(os.listdir(base)) if method != 'oracle' else ['']:
    run = os.path.join(base, name)
    ev = _json(os.path.join(run, 'eval.json'))
    if ev is not None:
      out.append((ev, _json(os.path.join(run, 'progress.json')) or {}, run))
  return out


def _median(xs):
  xs = [x for x in xs if x is not None]
  return float(np.median(xs)) if xs else None


def _fmt(x, nd=2):
  return '–' if x is None else (f'{x:,.0f}' if nd == 0 else f'{x:.{nd}f}')


def table(root, quick):
  rows, methods = [], ('oracle', 'agent', 'zeroshot', 'adapt', 'sac', 'ppo')
  oracle = {b: collect(root, 'oracle', b) for b in bodies(quick)}
  for body in bodies(quick):
    o = oracle[body][0][0]['time_to_goal_s'] if oracle[body] else None
    for m in methods:
      runs = collect(root, m, body)
      if not runs:
        continue
      ttg = _median([ev['time_to_goal_s'] for ev, _, _ in runs])
      first = [p.get('first_goal') for _, p, _ in runs]
      gps = _median([p.get('grad_steps_per_s') for _, p, _ in runs])
      rows.append(dict(method=m, body=body, ttg=ttg, ratio=(ttg / o if ttg and o else None),
                       speed=_median([ev['mean_speed_mps'] for ev, _, _ in runs]),
                       ret=_median([ev['episode_return'] for ev, _, _ in runs]),
                       steps=_median([f['env_steps'] for f in first if f]),
                       wall=_median([f['wall_s'] for f in first if f]), gps=gps,
                       seeds=f"{sum(ev['reached_goal'] for ev, _, _ in runs)}/{len(runs)}"))
  return rows


def write(rows, out_md, figdir, root, budget, argv):
  lines = ['| method | body | time to goal (s) | / oracle | mean speed (m/s) | return | env steps to first goal eval | '
           'wall-clock to it (s) | grad steps / s | seeds reaching goal |', '|' + '---|' * 10]
  for r in rows:
    lines.append(f"| {r['method']} | {r['body']} | {_fmt(r['ttg'])} | {_fmt(r['ratio'])} | {_fmt(r['speed'], 3)} | "
                 f"{_fmt(r['ret'])} | {_fmt(r['steps'], 0)} | {_fmt(r['wall'], 0)} | {_fmt(r['gps'])} | {r['seeds']} |")
  text = '\n'.join(lines)
  with open(out_md, 'w') as f:
    f.write('# Comparison table\n\nMade by `python benchmarks/compare.py ' + ' '.join(argv) + '` on one machine in one '
            f'run of the script (timings comparable). Env-step budget per learning trial: {budget:,} control steps. '
            'Medians over seeds; time to goal and speed from each trial\'s final deterministic evaluation; '
            '"first goal eval" from its evaluations during training (oracle: none, it is a search).\n\n'
            + text + '\n\nFigures: `' + os.path.relpath(figdir, os.path.dirname(out_md)) + '/`.\n')
  # The paper's locomotion figure for the median default-body run's learned gait.
  agent_runs = [r for r in collect(root, 'agent', 'default') if r[0]['reached_goal']]
  if agent_runs:
    agent_runs.sort(key=lambda r: r[0]['time_to_goal_s'])
    src = os.path.join(agent_runs[len(agent_runs) // 2][2], 'locomotion.png')
    if os.path.isfile(src):
      shutil.copy(src, os.path.join(figdir, 'locomotion_median_run.png'))
  # Training return across seeds (the paper's figure), against env steps and against wall-clock.
  for body in ('default',):
    runs = []
    for ev, _, run in collect(root, 'agent', body):
      path = os.path.join(run, 'episodes.csv')
      if os.path.isfile(path):
        with open(path) as f:
          e = list(csv.DictReader(f))
        runs.append(e)
    if runs:
      for xkey, label in (('env_steps', 'env steps'), ('wall_s', 'wall-clock (s)')):
        plots.returns(os.path.join(figdir, f'returns_{xkey}.png'),
                      [(np.array([float(r[xkey]) for r in e]), np.array([float(r['return']) for r in e]))
                       for e in runs], xlabel=label)
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--quick', action='store_true', help='tiny budgets, one variant, one seed: minutes')
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'compare'))
  p.add_argument('--seeds', type=int, default=5)
  p.add_argument('--variant-seeds', type=int, default=5)
  p.add_argument('--iterations', type=int, default=0, help='agent iterations (default: the preset\'s)')
  p.add_argument('--sb3-on-variants', action='store_true')
  p.add_argument('--engine', default='auto', choices=['auto', 'ray', 'serial'])
  p.add_argument('--address', help='Ray cluster address (default: a local Ray)')
  p.add_argument('--cpus-per-trial', type=int, default=2)
  p.add_argument('--out', default=os.path.join(ROOT, 'docs', 'results-compare.md'))
  a = p.parse_args(argv)
  if a.quick:
    a.seeds = a.variant_seeds = 1
  p1, p2, budget = plan(a)
  figdir = os.path.join(os.path.dirname(os.path.abspath(a.out)), 'figures', 'compare')
  os.makedirs(figdir, exist_ok=True)
  for phase in (p1, p2):
    for name, status, detail in run_trials(phase, a.engine, a.address, a.cpus_per_trial, cwd=ROOT):
      print(f'{status:8s} {name}: {detail}', flush=True)
  print(write(table(a.root, a.quick), a.out, figdir, a.root, budget, argv))


if __name__ == '__main__':
  main()
