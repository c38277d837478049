"""How hard is a body? Box centre, random gaits and the speed oracle, one fixed gait per episode.

  python benchmarks/landscape.py [XML ...] [--random 200] [--seed 0] [--oracle-evals 600] [--jobs 2]
                                 [--limit-candidates 96] [--limit-rounds 4]
                                 [--limit-restarts 3] [--limit-polish 3000]
  python benchmarks/landscape.py --sweep [--out docs/model.md] [--root runs/landscape]
Clean sensors, no process noise, the 20 s training episode. Per body: the box centre's time to goal,
the fraction of N seeded uniform random gaits that reach the goal, their median and 10th-percentile
time (failures count as slower than 20 s, so a median beyond 20 s prints "> 20"), the speed
oracle's time and gait, and the schedule limit (the best gait re-picked every agent step), both cached.
With no XML: the default body and every shipped variant, and the zero-shot ratio (the default
body's oracle gait run unchanged, over the body's own oracle time).
--sweep runs the default body over N_f x eps_f x amplitude bound, keeps each cell's result under
--root (a rerun skips finished cells) and writes the table into docs/model.md between markers;
--write-docs does the same for the body rows.
Prints, does not assert.
"""

import argparse
import itertools
import json
import os
import sys
from multiprocessing import Pool

import numpy as np

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import crawler_env
import rundir
from baselines import limit, oracle
from bench.common import ROOT
from crawler_env import rollout
from crawler_env.agent_view import time_ratio
from crawler_env.stats import percentile_time

SWEEP = dict(
  friction_anisotropy=(1.5, 2.0, 2.5), friction_smoothing=(0.005, 0.01, 0.02), amplitude=(0.5, 0.6, 0.75, 1.0)
)


SWEEP_NOTE = (
  'Default body, every other number as in `assets/crawler.xml`. Criteria: centre "none", random reach '
  '<= 33%, oracle <= 5 s; the chosen cell is N_f = 2, eps_f = 0.01, amplitude 0.6.\n\n'
)


def landscape(
  xml=None,
  n_random=200,
  seed=0,
  oracle_evals=600,
  numerics=None,
  reference_gait=None,
  with_limit=False,
  limit_opts=None,
):
  """One body's landscape row (dict); times in s, None where the goal is not reached within 20 s.
  with_limit adds the schedule limit (baselines/limit.py, cached), the best gait schedule; limit_opts: its
  search budget (candidates, rounds; default the limit's own)."""
  numerics = numerics or {}
  physics = rollout.physics_for(xml, **numerics)
  bounds = physics.body.gait_bounds()
  centre, _ = rollout.time_to_goal(physics, rollout.box_centre(bounds), bounds=bounds)
  times = [rollout.time_to_goal(physics, g, bounds=bounds)[0] for g in rollout.random_gaits(n_random, bounds, seed)]
  best = oracle.reference(xml, evals=oracle_evals, seed=seed, numerics=numerics) if oracle_evals else None  # cached
  b = physics.body
  row = dict(
    body=os.path.basename(xml or crawler_env.DEFAULT_XML)[:-4],
    friction_anisotropy=b.anisotropy,
    friction_smoothing=b.smoothing,
    amplitude_bound=float(bounds[1][0]),
    omega_max=float(bounds[1][-1]),
    centre_s=centre,
    random_n=n_random,
    random_reach=float(np.mean([x is not None for x in times])) if times else None,
    # Percentiles of actual gaits' times, a gait that fails ranked last (the median of 200 is the 100th).
    random_median_s=percentile_time(times, 0.5),
    random_p10_s=percentile_time(times, 0.1),
    oracle_s=best['time_to_goal_s'] if best else None,
    oracle_gait=best['gait_params_first'] if best else None,
  )
  if with_limit:
    lim = limit.reference(xml, oracle_evals=oracle_evals, numerics=numerics or None, **(limit_opts or {}))
    row['limit_s'] = lim['time_to_goal_s']
  if reference_gait is not None and len(reference_gait) != len(bounds[0]):
    row['zero_shot_s'] = row['zero_shot_ratio'] = None
    row['zero_shot_na'] = True  # another number of actuators: the default gait does not apply
  elif reference_gait is not None:
    ref, _ = rollout.time_to_goal(physics, reference_gait, bounds=bounds)
    row['zero_shot_s'] = ref
    row['zero_shot_ratio'] = time_ratio(ref, row['oracle_s'])
  return row


def _fmt(x, nd=2, none='none'):
  return none if x is None else f'{x:.{nd}f}'


def table(rows, zero_shot=False):
  head = [
    'body',
    'N_f',
    'eps_f',
    'amplitude',
    'centre (s)',
    'random reach',
    'random median (s)',
    'random p10 (s)',
    'oracle (s)',
    'oracle gait (A0 A1 A2 B1 B2 [dphi] omega)',
  ]
  with_limit = any('limit_s' in r for r in rows)
  if with_limit:
    head += ['schedule limit (s)', 'oracle / limit']
  if zero_shot:
    head += ['default gait (s)', 'zero-shot ratio']
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  for r in rows:
    gait = ' '.join(f'{x:.2f}' for x in r['oracle_gait']) if r.get('oracle_gait') else '–'
    cells = [
      r['body'],
      f'{r["friction_anisotropy"]:g}',
      f'{r["friction_smoothing"]:g}',
      f'{r["amplitude_bound"]:g}',
      _fmt(r['centre_s']),
      f'{r["random_reach"]:.0%} of {r["random_n"]}',
      _fmt(r['random_median_s'], none='> 20'),
      _fmt(r['random_p10_s'], none='> 20'),
      _fmt(r['oracle_s']),
      gait,
    ]
    if with_limit:
      lim, o = r.get('limit_s'), r.get('oracle_s')
      cells += [_fmt(lim), _fmt(time_ratio(o, lim), none='–')]
    if zero_shot:
      ratio = r.get('zero_shot_ratio')
      if r.get('zero_shot_na'):
        cells += ['–', 'n/a (other actuators)']
      else:
        cells += [_fmt(r.get('zero_shot_s')), 'fails' if r.get('zero_shot_s') is None else _fmt(ratio)]
    lines.append('| ' + ' | '.join(cells) + ' |')
  return '\n'.join(lines)


def _row_job(args):
  xml, n, seed, evals, ref, limit_opts = args
  return landscape(xml, n, seed, evals, reference_gait=ref, with_limit=evals > 0, limit_opts=limit_opts)


def _sweep_job(args):
  path, numerics, n, seed, evals = args
  if os.path.isfile(path):
    with open(path) as f:
      return json.load(f)
  amp = numerics.pop('amplitude')
  row = landscape(None, n, seed, evals, numerics=dict(numerics, gait_bounds=(amp, crawler_env.gait.OMEGA_MAX)))
  rundir.write_json(os.path.dirname(path), os.path.basename(path), row)
  return row


def sweep(root, n, seed, evals, jobs):
  os.makedirs(root, exist_ok=True)
  cells = []
  for nf, eps, amp in itertools.product(*SWEEP.values()):
    name = f'nf{nf:g}_eps{eps:g}_amp{amp:g}.json'
    cells.append(
      (os.path.join(root, name), dict(friction_anisotropy=nf, friction_smoothing=eps, amplitude=amp), n, seed, evals)
    )
  rows = []
  with Pool(jobs) as pool:
    for row in pool.imap(_sweep_job, cells):
      rows.append(row)
      print(table([row]).splitlines()[-1], flush=True)
  return rows


def write_block(text, out, marker):
  """Replaces the block between `marker`'s begin/end comments in `out`, or appends one."""
  begin, end = f'<!-- {marker}:begin -->', f'<!-- {marker}:end -->'
  block = f'{begin}\n{text}\n{end}'
  old = open(out).read() if os.path.isfile(out) else ''
  if begin in old and end in old:
    new = old[: old.index(begin)] + block + old[old.index(end) + len(end) :]
  else:
    new = old.rstrip('\n') + '\n\n' + block + '\n'
  with open(out, 'w') as f:
    f.write(new)


def _made_by(argv):
  return f'Made by `python benchmarks/landscape.py {" ".join(argv)}`.\n\n'


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('xml', nargs='*')
  p.add_argument('--random', type=int, default=200)
  p.add_argument('--seed', type=int, default=0)
  p.add_argument('--oracle-evals', type=int, default=600)
  p.add_argument('--jobs', type=int, default=2)
  p.add_argument('--limit-candidates', type=int, default=limit.CANDIDATES, help="the schedule limit's search budget")
  p.add_argument('--limit-rounds', type=int, default=limit.ROUNDS)
  p.add_argument('--limit-restarts', type=int, default=limit.RESTARTS)
  p.add_argument('--limit-polish', type=int, default=limit.POLISH_EVALS)
  p.add_argument('--json', help='also write the rows here')
  p.add_argument('--sweep', action='store_true')
  p.add_argument('--write-docs', action='store_true', help='write the body rows into --out (docs/model.md)')
  p.add_argument('--root', default=os.path.join(ROOT, 'runs', 'landscape'))
  p.add_argument('--out', default=os.path.join(ROOT, 'docs', 'model.md'))
  a = p.parse_args(argv)
  try:
    if a.sweep:
      rows = sweep(a.root, a.random, a.seed, a.oracle_evals, a.jobs)
      write_block(_made_by(argv) + SWEEP_NOTE + table(rows), a.out, 'landscape-sweep')
      print(table(rows))
      return
    xmls = a.xml or [crawler_env.DEFAULT_XML] + list(crawler_env.variants().values())
    for x in xmls:
      rollout.physics_for(x)  # one clear error on a broken body, before any work
    ref = None
    if not a.xml or len(xmls) > 1:
      ref = landscape(xmls[0], 0, a.seed, a.oracle_evals)['oracle_gait']
    with Pool(a.jobs) as pool:
      opts = dict(
        candidates=a.limit_candidates, rounds=a.limit_rounds, restarts=a.limit_restarts, polish_evals=a.limit_polish
      )
      rows = pool.map(_row_job, [(x, a.random, a.seed, a.oracle_evals, ref, opts) for x in xmls])
  except crawler_env.CrawlerModelError as e:
    raise SystemExit(f'error: {e}') from None
  print(table(rows, zero_shot=ref is not None))
  if a.write_docs:
    write_block(_made_by(argv) + table(rows, zero_shot=ref is not None), a.out, 'landscape-bodies')
  if a.json:
    with open(a.json, 'w') as f:
      json.dump(rows, f, indent=2)


if __name__ == '__main__':
  main()
