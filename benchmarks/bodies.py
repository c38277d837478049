"""Every body from scratch with one recipe: the `cpu` preset trained on each shipped body, nothing tuned per body.

  python benchmarks/bodies.py [--seeds 3] [--preset cpu] [--bodies default,stiff_body,...] [--root runs/bodies]
                              [--records docs/results/bodies] [--out docs/results-bodies.md]
                              [--engine auto|ray|serial] [--cpus-per-trial 1] [--table-only]
                              [--only default/cpu/3,...] [--beside-plain docs/results/bodies-plain]
                              [field=value ...]
Each trial trains the preset from scratch on one body (one thread) and evaluates its best checkpoint on 20
held-out sensor-noise seeds (123-142, never used by selection, which runs on 10,000 on). Each finished trial
leaves a small record in --records (committed), and a rerun, here or in a fresh clone, runs only the trials
without a usable record, so the table can be completed over several sittings. Per body the table gives the
median of the seeds' 20-episode medians, the 10th and 90th percentiles of all their episodes, the ratio to
the body's schedule limit (and the worst seed's), and the median seed's env steps and wall-clock to its
first evaluation within 1.5x and 1.25x of the limit. A body whose limit search finds no arriving schedule
shows `none` for the limit and the distance the learner's median episode travelled. --beside-plain RECORDS adds
a second table, each body's trials beside the plain model's (the same trials with ground.on=false, their records
in RECORDS, run there with --records RECORDS ground.on=false in the same hours): both medians and their change,
both training times (median over seeds, and each seed's pair's change) and the grounded latent's figures from
eval.json (s1's fit residual and its own error, the centre-of-mass forecast at 1 and 2 s). Prints, does not
assert.
"""

import argparse
import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import crawler_env
from bench.common import ROOT, cm, command, fmt, repo_path, shipped_bodies, trial_parser
from bench.records import (
  latent_at,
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
from bench.runner import Trial, train_command
from crawler_env.agent_view import time_ratio
from crawler_env.stats import MEDIAN_NOTE, median_time, percentile_time

BODIES = ('default', 'easy_grip', 'soft_body', 'heavy_body', 'sticky_ground', 'stiff_body', 'crawler3', 'crawler4')
MILESTONES = (1.5, 1.25)  # the first evaluation within these ratios of the limit


def bodies(names=None):
  """{name: xml} of the bodies asked for (all of BODIES by default); an unknown name is one error."""
  names = names.split(',') if names else list(BODIES)
  known = shipped_bodies()
  unknown = [n for n in names if n not in known]
  if unknown:
    raise SystemExit(f'error: unknown bodies {unknown}; shipped: {sorted(known)}')
  return {n: known[n] for n in names}


def plan(a):
  """One trial per (body, seed): `train.py --preset P --seed S --xml BODY threads=1 [overrides]`."""
  trials = []
  for body, xml in bodies(a.bodies).items():
    for s in range(a.seeds):
      trials.append(
        Trial(
          f'{body}/{a.preset}/{s}',
          os.path.join(a.root, body, a.preset, f'seed{s}'),
          train_command(a.preset, s, ['--xml', repo_path(xml)], a.overrides),
        )
      )
  return trials


def _distance(ev):
  """m the median episode travelled (records before distance_m: speed times duration)."""
  if 'distance_m' in ev:
    return ev['distance_m']
  return ev['mean_speed_mps'] * ev['episode_time_s'] if ev.get('episode_time_s') else None


def table(recs, names, preset, seeds, limits=None):
  """One row per body with at least one record, measured against the body's current limit (`limit_of`;
  limits: {body: s} instead); "receding" is the limit the trials themselves were measured against."""
  rows = []
  for body in names:
    runs = [recs[n] for n in (f'{body}/{preset}/{s}' for s in range(seeds)) if n in recs]
    if not runs:
      continue
    lim = limits.get(body) if limits is not None else limit_of(runs[0])
    row = dict(body=body, **seed_cells(runs, limit_s=lim))
    times = row['seed_times_s']
    episodes = [t for r in runs for t in r['eval'].get('episode_times_s', [r['eval']['time_to_goal_s']])]
    row.update(
      p10_s=percentile_time(episodes, 0.1),
      p90_s=percentile_time(episodes, 0.9),
      limit_s=lim,
      receding_limit_s=runs[0]['progress'].get('limit_time_to_goal_s'),
      worst_limit_ratio=time_ratio(None if None in times else max(times), lim),
      distance_m=median_time([_distance(r['eval']) for r in runs]) if row['time_to_goal_s'] is None else None,
      train_wall_s=median_time([r['progress']['counters']['wall_s'] for r in runs]),
      env_steps=median_time([r['progress']['counters']['env_steps'] for r in runs]),
    )
    for x in MILESTONES:
      at = [milestone(r, lim, x) for r in runs]
      row.update(
        {
          f'env_steps_to_{x}x': reached(at, 'env_steps'),
          f'wall_s_to_{x}x': reached(at, 'wall_s'),
          f'seeds_to_{x}x': sum(bool(m) for m in at),
        }
      )
    rows.append(row)
  return rows


PLAIN = 'ground.on=false'  # the plain model: the trials --beside-plain reads


def _change(a, b):
  return f'{a / b - 1:+.1%}' if a and b else '–'


def _latent_cm(runs, *path):
  """The median over the records' eval.json `latent` of the figure at path, in cm ('–' where none has it)."""
  vals = [v for v in (latent_at(r['eval'], *path) for r in runs) if v is not None]
  return cm(median_time(vals) if vals else None, 2)


def beside(recs, plain, names, preset, seeds):
  """The side-by-side table's lines: per body with a pair, the grounded trials (recs) against the plain
  model's (plain), seed s beside seed s."""
  head = [
    'body',
    'pairs',
    'grounded (s)',
    'plain (s)',
    'change',
    'grounded training (s)',
    'plain training (s)',
    'change',
    "each pair's training change",
    's1 fit residual (cm)',
    's1 own error (cm)',
    'COM forecast 1 s (cm)',
    'COM forecast 2 s (cm)',
  ]
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  wall = lambda r: r['progress']['counters']['wall_s']
  for body in names:
    pairs = [(recs.get(n), plain.get(n)) for n in (f'{body}/{preset}/{s}' for s in range(seeds))]
    pairs = [(g, q) for g, q in pairs if g and q]
    if not pairs:
      continue
    g, q = [p[0] for p in pairs], [p[1] for p in pairs]
    tg, tq = (median_time([r['eval']['time_to_goal_s'] for r in side]) for side in (g, q))
    wg, wq = (median_time([wall(r) for r in side]) for side in (g, q))
    cells = [
      body,
      str(len(pairs)),
      fmt(tg) if tg else 'fails',
      fmt(tq) if tq else 'fails',
      _change(tg, tq),
      fmt(wg, 0),
      fmt(wq, 0),
      _change(wg, wq),
      ', '.join(_change(wall(a), wall(b)) for a, b in pairs),
      _latent_cm(g, 'com_residual_m'),
      _latent_cm(g, 'com_filter_error_m'),
      _latent_cm(g, 'forecast_com_error_m', '1'),
      _latent_cm(g, 'forecast_com_error_m', '2'),
    ]
    lines.append('| ' + ' | '.join(cells) + ' |')
  return lines


def write(rows, recs, out, argv, preset, plain_lines=None, plain_dir=None):
  head = [
    'body',
    'median (s)',
    'seeds (s)',
    'p10-p90 (s)',
    'limit (s)',
    '/ limit',
    'worst seed / limit',
    'receding limit (s)',
    'robust (s)',
    'env steps to 1.5x (seeds)',
    'wall-clock to 1.5x (s)',
    'env steps to 1.25x (seeds)',
    'wall-clock to 1.25x (s)',
    'training (s)',
  ]
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  for r in rows:
    med = fmt(r['time_to_goal_s']) if r['time_to_goal_s'] else f'fails ({fmt(r["distance_m"])} m)'
    spread = f'{fmt(r["p10_s"])}-{fmt(r["p90_s"]) if r["p90_s"] else "fails"}'
    cells = [
      r['body'],
      med,
      seed_times(r['seed_times_s']),
      spread,
      fmt(r['limit_s']) if r['limit_s'] else 'none',
      fmt(r['limit_ratio']),
      fmt(r['worst_limit_ratio']),
      fmt(r.get('receding_limit_s')),
      robust_cell(r),
    ]
    for x in MILESTONES:
      cells += [f'{fmt(r[f"env_steps_to_{x}x"], 0)} ({r[f"seeds_to_{x}x"]}/{r["seeds"]})', fmt(r[f'wall_s_to_{x}x'], 0)]
    cells.append(fmt(r['train_wall_s'], 0))
    lines.append('| ' + ' | '.join(cells) + ' |')
  if plain_lines:
    lines += [
      '',
      f'## Beside the plain model (`{PLAIN}`, records in `{os.path.relpath(plain_dir, ROOT)}/`)',
      '',
      "Each grounded seed trained in the same hours as the plain model's same seed, one thread each, the two at "
      'once; medians over the pairs. "s1 fit residual": the RMS residual of the affine fit of the true centre of '
      'mass on the filtered s1 over an episode; "s1 own error": the grounded s1 (x 0.1 m) against the centre of '
      "mass, no fit; the forecast: the open-loop centre-of-mass error from a posterior at 0.5 s (eval.json's "
      '`latent`, docs/agent.md).',
      '',
      *plain_lines,
    ]
  text = '\n'.join(lines)
  write_page(
    out,
    (
      f'# Every body from scratch, one recipe (`--preset {preset}`)\n\nMade by `'
      + command('benchmarks/bodies.py', argv)
      + '` from the trial records in `docs/results/bodies/` (each made on this 2-core machine, one thread per '
      'trial, two side by side; a record is reused while its command, config and body are unchanged). Each seed '
      'trains from scratch and is evaluated on 20 held-out sensor-noise seeds (noisy sensors, 200 s); "median" '
      "is the median of the seeds' 20-episode medians, p10-p90 the spread of all their episodes. "
      + MEDIAN_NOTE
      + ' "/ limit" divides by the body\'s schedule limit (its best gait schedule at the agent\'s interface, '
      'clean sensors: the best of several searches, `docs/results-limits.md`); '
      "the milestones are the median seed's env steps and training wall-clock at its first "
      'evaluation (5 seeds) within that ratio of the limit, a seed that never got there ranked last. "robust" is '
      "the median of the seeds' robustness figures: the same 20 held-out seeds from a randomised start "
      '(strains within 10% of rest, speeds within 0.05 m/s) with the training process noise on ("–": records '
      'made before the figure). "receding limit": the one receding-horizon search the limit was before, which '
      'these trials were measured against during training ("–" in a wall-clock column: a record made before its '
      'curve kept the wall-clock, whose first evaluation within the ratio is another than its own milestone).'
    ),
    text,
    rows,
    recs,
  )
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = trial_parser(__doc__, 'bodies')
  p.add_argument('--preset', default='cpu')
  p.add_argument('--bodies', help=f'comma-separated (default: {",".join(BODIES)})')
  p.add_argument('--beside-plain', help="records of the plain model's trials (ground.on=false): a side-by-side table")
  p.add_argument('--only', help='comma-separated trial names (body/preset/seed) to run; the table shows all')
  p.add_argument('overrides', nargs='*', help='field=value for every trial')
  a = p.parse_args(argv)
  for xml in bodies(a.bodies).values():
    try:
      crawler_env.load(xml)  # one clear error on a body that is not a crawler, before any training
    except crawler_env.CrawlerModelError as e:
      raise SystemExit(f'error: {e}') from None
  trials = plan(a)
  only = set(a.only.split(',')) if a.only else None
  todo = [] if a.table_only else [t for t in trials if only is None or t.name in only]
  try:
    if todo:
      run_phase(todo, a.records, a.engine, a.address, a.cpus_per_trial, method='agent', rerun_stale=a.rerun_stale)
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  recs = read_records(a.records, trials)
  names = list(bodies(a.bodies))
  plain_lines = None
  if a.beside_plain:
    ns = argparse.Namespace(**dict(vars(a), overrides=[*a.overrides, PLAIN]))
    plain = read_records(a.beside_plain, plan(ns))
    plain_lines = beside(recs, plain, names, a.preset, a.seeds)
    recs = dict(recs, **{f'plain:{k}': v for k, v in plain.items()})
  rows = table(recs, names, a.preset, a.seeds)
  print(write(rows, recs, a.out, argv, a.preset, plain_lines, a.beside_plain))


if __name__ == '__main__':
  main()
