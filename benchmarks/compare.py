"""Side by side, one machine, one run: speed oracle, box centre, random gaits, the agent, SAC and PPO
per body, and on the hard bodies the default-body agent zero-shot and adapted (`--init-from`).

  python benchmarks/compare.py [--quick] [--root runs/compare] [--seeds 5] [--variant-seeds 5]
                               [--iterations 60] [--bodies default,soft_body,...] [--engine auto|ray|serial]
Runs (or reuses: finished trials are skipped) ordinary run directories under --root, then writes
docs/results-compare.md (the table), docs/results-compare.json (one object per row) and a figure of
the median evaluation time to goal against env steps with the seed spread. Prints, does not assert.
"""

import argparse
import os
import shutil
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import crawler_env  # noqa: E402
from agent import plots, run_dir  # noqa: E402
from baselines.sweep import Trial, python, run_trials  # noqa: E402
from benchmarks.common import ROOT, command, fmt  # noqa: E402
from crawler_env.agent_view import NEAR_ORACLE  # noqa: E402
from pipeline.config import make_config  # noqa: E402
from pipeline.stats import MEDIAN_NOTE, median_time  # noqa: E402

HARD = ('stiff_body', 'soft_body', 'heavy_body', 'sticky_ground')
METHODS = ('limit', 'oracle', 'centre', 'random', 'agent', 'zeroshot', 'adapt', 'sac', 'ppo')
COLUMNS = ('method', 'body', 'time_to_goal_s', 'oracle_ratio', 'limit_ratio', 'seeds_reaching', 'seeds',
           'env_steps_to_near_oracle', 'seeds_near_oracle', 'wall_s_to_near_oracle', 'grad_steps_per_s')


def bodies(a):
  shipped = dict(default=crawler_env.DEFAULT_XML, **crawler_env.variants())
  names = a.bodies.split(',') if a.bodies else (['default', 'soft_body'] if a.quick else ['default', *HARD])
  unknown = [n for n in names if n not in shipped]
  if unknown:
    raise SystemExit(f'error: unknown bodies {unknown}; shipped: {sorted(shipped)}')
  return {n: shipped[n] for n in names}


def plan(a):
  """Two phases of trials: phase 2 (zero-shot, adaptation) needs phase 1's default-body agents."""
  preset = 'smoke' if a.quick else 'cpu'
  cfg = make_config(preset, [f'iterations={a.iterations}'] if a.iterations else [])
  run = cfg.run
  agent_args = ['--preset', preset, 'eval_every=1', f'iterations={run.iterations}']
  budget = (run.prefill + run.iterations * run.env_steps_per_iter) * cfg.world.action_repeat
  sb3_args = ['--env-steps', str(budget), '--eval-every', str(budget if a.quick else budget // 20),
              '--eval-time-limit', str(cfg.world.time_limit)]
  oracle_evals = '24' if a.quick else '600'
  d = lambda *p: os.path.join(a.root, *p)
  p1, p2 = [], []
  limit_args = ['--candidates', '16', '--rounds', '2'] if a.quick else []
  for body, xml in bodies(a).items():
    p1.append(Trial(f'limit/{body}', d('limit', body), python('-m', 'baselines.limit', '--xml', xml, '--logdir',
                                                              d('limit', body), '--oracle-evals', oracle_evals,
                                                              '--out', d('limit', body, 'schedule.json'), *limit_args)))
    p1.append(Trial(f'oracle/{body}', d('oracle', body), python('-m', 'baselines.oracle', '--xml', xml,
                                                                '--logdir', d('oracle', body), '--evals', oracle_evals)))
    p1.append(Trial(f'centre/{body}', d('centre', body), python('-m', 'baselines.oracle', '--xml', xml, '--baseline',
                                                                'centre', '--logdir', d('centre', body))))
    for s in range(a.seeds if body == 'default' else a.variant_seeds):
      run_d = d('random', body, f'seed{s}')
      p1.append(Trial(f'random/{body}/{s}', run_d, python('-m', 'baselines.oracle', '--xml', xml, '--baseline', 'random',
                                                          '--env-steps', str(budget), '--seed', str(s), '--logdir', run_d)))
      run_d = d('agent', body, f'seed{s}')
      p1.append(Trial(f'agent/{body}/{s}', run_d, python('train.py', '--logdir', run_d, '--seed', str(s), '--xml', xml,
                                                         *agent_args)))
      if body == 'default' or a.sb3_on_variants:
        for algo in ('sac', 'ppo'):
          run_d = d(algo, body, f'seed{s}')
          p1.append(Trial(f'{algo}/{body}/{s}', run_d, python('-m', 'baselines.sb3', '--algo', algo, '--logdir', run_d,
                                                              '--xml', xml, '--seed', str(s), *sb3_args)))
      if body != 'default':
        src = d('agent', 'default', f'seed{s}')
        run_d = d('zeroshot', body, f'seed{s}')
        p2.append(Trial(f'zeroshot/{body}/{s}', run_d, python('evaluate.py', src, '--xml', xml, '--out', run_d)))
        run_d = d('adapt', body, f'seed{s}')
        # An initialised agent needs only a replay long enough for one batch before it trains.
        p2.append(Trial(f'adapt/{body}/{s}', run_d, python('train.py', '--logdir', run_d, '--seed', str(s), '--xml', xml,
                                                           '--init-from', src, *agent_args,
                                                           f'prefill={cfg.learner.seq_len + 1}')))
  return p1, p2, budget


def collect(root, method, body):
  """Per-seed (eval, progress, run dir) for one row of the table."""
  base = os.path.join(root, method, body)
  if not os.path.isdir(base):
    return []
  out = []
  for name in sorted(os.listdir(base)) if method not in ('limit', 'oracle', 'centre') else ['']:
    run = os.path.join(base, name)
    ev = run_dir.read_json(run, run_dir.EVAL)
    if ev is not None:
      out.append((ev, run_dir.read_json(run, run_dir.PROGRESS) or {}, run))
  return out


def _median(xs):
  xs = [x for x in xs if x is not None]
  return float(np.median(xs)) if xs else None


def curve(method, run):
  """(env steps, time to goal or nan) of a trial's evaluations during training."""
  if method in ('agent', 'adapt'):
    return run_dir.eval_times(run)
  if method in ('sac', 'ppo'):
    ev = (run_dir.read_json(run, run_dir.PROGRESS) or {}).get('evaluations', [])
    return (np.array([e['env_steps'] for e in ev], float),
            np.array([np.nan if e['time_to_goal_s'] is None else e['time_to_goal_s'] for e in ev], float))
  return np.zeros(0), np.zeros(0)


def table(root, names):
  rows = []
  for body in names:
    oracle, limit = collect(root, 'oracle', body), collect(root, 'limit', body)
    o = oracle[0][0]['time_to_goal_s'] if oracle else None
    lim = limit[0][0]['time_to_goal_s'] if limit else None
    for m in METHODS:
      runs = collect(root, m, body)
      if not runs:
        continue
      times = [ev['time_to_goal_s'] for ev, _, _ in runs]
      med = median_time(times)
      near = [p.get('first_near_oracle') for _, p, _ in runs]
      if m in ('limit', 'oracle'):
        near = [dict(env_steps=None, wall_s=None)]
      rows.append(dict(method=m, body=body, time_to_goal_s=med, oracle_ratio=(med / o if med and o else None),
                       limit_ratio=(med / lim if med and lim else None),
                       seeds_reaching=sum(t is not None for t in times), seeds=len(runs),
                       env_steps_to_near_oracle=_median([n['env_steps'] for n in near if n]),
                       seeds_near_oracle=sum(bool(n) for n in near) if m not in ('limit', 'oracle') else None,
                       wall_s_to_near_oracle=_median([n['wall_s'] for n in near if n]),
                       grad_steps_per_s=_median([p.get('grad_steps_per_s') for _, p, _ in runs])))
  return rows


def write(rows, out_md, figdir, root, budget, argv, names):
  lines = ['| method | body | median time to goal (s) | / oracle | / limit | seeds reaching goal | env steps to '
           f'<= {NEAR_ORACLE}x oracle (seeds there) | wall-clock to it (s) | grad steps / s |', '|' + '---|' * 9]
  for r in rows:
    near = '–' if r['seeds_near_oracle'] is None else f"{fmt(r['env_steps_to_near_oracle'], 0)} ({r['seeds_near_oracle']}/{r['seeds']})"
    lines.append(f"| {r['method']} | {r['body']} | {fmt(r['time_to_goal_s']) if r['time_to_goal_s'] else 'fails'} | "
                 f"{fmt(r['oracle_ratio'])} | {fmt(r['limit_ratio'])} | {r['seeds_reaching']}/{r['seeds']} | {near} | "
                 f"{fmt(r['wall_s_to_near_oracle'], 0)} | {fmt(r['grad_steps_per_s'])} |")
  text = '\n'.join(lines)
  rel = os.path.relpath(figdir, os.path.dirname(out_md))
  with open(out_md, 'w') as f:
    f.write('# Comparison table\n\nMade by `' + command('benchmarks/compare.py', argv) + '` on one machine in one '
            f'run of the script (timings comparable). Env-step budget per learning trial: {budget:,} control steps '
            '(the box centre needs none; random gaits spend the same budget one 20 s episode each). ' + MEDIAN_NOTE +
            ' Time to goal from each trial\'s final '
            'deterministic evaluation (for the agent the median over its 20 sensor-noise seeds; noisy sensors, 200 s); '
            '"/ oracle" divides by the speed oracle (best fixed gait, clean sensors), "/ limit" by the schedule limit '
            '(best gait schedule at the agent\'s interface, clean sensors; docs/baselines.md); '
            f'"env steps to <= {NEAR_ORACLE}x oracle" is the median over the seeds that got there of the env steps '
            'at the first evaluation within that ratio.\n\n'
            + text + f'\n\nFigures: `{rel}/`. JSON: `{os.path.basename(out_md)[:-3]}.json`.\n')
  run_dir.write_json(os.path.dirname(os.path.abspath(out_md)), os.path.basename(out_md)[:-3] + '.json', rows)
  for body in names:
    curves, oracle, limit = {}, collect(root, 'oracle', body), collect(root, 'limit', body)
    for m in ('agent', 'adapt', 'sac', 'ppo'):
      c = [curve(m, run) for _, _, run in collect(root, m, body)]
      if any(len(x) for x, _ in c):
        curves[m] = c
    if curves:
      plots.eval_curves(os.path.join(figdir, f'eval_time_{body}.png'), curves,
                        oracle[0][0]['time_to_goal_s'] if oracle else None, title=body,
                        limit_s=limit[0][0]['time_to_goal_s'] if limit else None)
  agent_runs = sorted((r for r in collect(root, 'agent', 'default') if r[0]['reached_goal']),
                      key=lambda r: r[0]['time_to_goal_s'])
  if agent_runs:
    src = os.path.join(agent_runs[len(agent_runs) // 2][2], 'locomotion.png')
    if os.path.isfile(src):
      shutil.copy(src, os.path.join(figdir, 'locomotion_median_run.png'))
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--quick', action='store_true', help='tiny budgets, one hard body, one seed: minutes')
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'compare'))
  p.add_argument('--seeds', type=int, default=5)
  p.add_argument('--variant-seeds', type=int, default=5)
  p.add_argument('--iterations', type=int, default=0, help='agent iterations (default: the preset\'s)')
  p.add_argument('--bodies', help='comma-separated body names (default: default and the hard bodies)')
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
  names = list(bodies(a))
  print(write(table(a.root, names), a.out, figdir, a.root, budget, argv, names))


if __name__ == '__main__':
  main()
