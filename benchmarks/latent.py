"""The grounded latent beside the plain one, and what each of its refinements brings: `--preset cpu` (the grounded
block) trained from scratch on a body, each refinement taken away alone, beside `--preset cpu ground.on=false`.

  python benchmarks/latent.py [--seeds 3] [--body default] [--root runs/latent] [--records docs/results/latent]
                              [--plain docs/results/bodies-plain] [--out docs/results-latent.md]
                              [--engine auto|ray|serial] [--variants defaults,no-start,...] [--table-only]
                              [field=value ...]
Each trial is a bodies-benchmark trial (one thread, 20 held-out seeds), the grounded ones' records in --records,
the plain model's read from --plain. The page gives, for the plain and the grounded model, the median of the
seeds' 20-episode medians and its ratio to the limit, and eval.json's `latent` (median over seeds): the affine-fit
residual of the true centre of mass on the filtered s1, of the strain on s2 (fraction of its range), the
open-loop centre-of-mass forecast error at 0.5, 1 and 2 s and the sensors' at 1 s. Plain records made before the
latent was measured have no such figures; each cell says how many seeds it rests on. Targets (issue 26): residual
<= 1 cm and <= 10%, forecast <= 1 cm at 1 s and <= 3 cm at 2 s, no slower than the plain model.
Prints, does not assert.
"""

import argparse
import os
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from agent.config import GroundConfig
from bench.common import ROOT, cm, command, fmt, script, trial_parser
from bench.records import limit_of, read_records, run_phase, seed_cells, write_page
from crawler_env.stats import MEDIAN_NOTE, median_time

bodies = script('bodies')  # the same trials, one recipe per variant

HORIZONS = ('0.5', '1', '2')


# The grounded variants, each a table row: (name, the group's fields beside ground.on=true, tag in trial names
# and run dirs). The group's defaults first, then each refinement taken away alone, then none of them (the
# bare block); each row names every field of the group.
DEFAULTS = GroundConfig().refinements()
BARE = GroundConfig.bare().refinements()
_ROWS = (
  ("grounded: the group's defaults (`ground.on=true`)", {}, 'defaults'),
  (
    'without the start offsets: learned TOF offsets (`start_offsets=False start_steps=0`)',
    dict(start_offsets=False, start_steps=0),
    'no-start',
  ),
  ('without the physical IMU term (`imu_physics=0`)', dict(imu_physics=0.0), 'no-imu'),
  ("with the IMU term's free form (`imu_form=free imu_spring=10`)", dict(imu_form='free', imu_spring=10.0), 'free-imu'),
  ("with s2 in centimetres, not the body's strain scale (`strain_unit=0.01`)", dict(strain_unit=0.01), 'su0.01'),
  ('the bare block: none of them', BARE, 'bare'),
)
VARIANTS = tuple(
  (name, [f'ground.{k}={v}' for k, v in dict(DEFAULTS, **fields).items()], tag) for name, fields, tag in _ROWS
)


def plan(a, grounded=True, variant=(), tag=''):
  extra = ['ground.on=true', *variant] if grounded else ['ground.on=false']
  ns = argparse.Namespace(bodies=a.body, seeds=a.seeds, preset='cpu', root=a.root, overrides=extra + a.overrides)
  trials = bodies.plan(ns)
  if tag:  # cpu-TAG: its own records and run directories
    for t in trials:
      body, preset, seed = t.name.split('/')
      t.name = f'{body}/{preset}-{tag}/{seed}'
      t.run_dir = os.path.join(a.root, body, f'{preset}-{tag}', f'seed{seed}')
  return trials


def _median(values):
  values = [v for v in values if v is not None]
  return median_time(values) if values else None


def row(name, runs, limit_s=None):
  """A table row from a model's records, against limit_s (default: the body's current limit, `limit_of`)."""
  lim = limit_s if limit_s is not None else limit_of(runs[0]) if runs else None
  out = dict(model=name, **seed_cells(runs, limit_s=lim), limit_s=lim)
  lat = [r['eval'].get('latent') for r in runs]
  lat = [x for x in lat if x]
  out['latent_seeds'] = len(lat)
  out['com_residual_m'] = _median([x['com_residual_m'] for x in lat])
  out['strain_residual_of_range'] = _median([x['strain_residual_of_range'] for x in lat])
  out['step_mean_strain_residual_of_range'] = _median([x.get('step_mean_strain_residual_of_range') for x in lat])
  for h in HORIZONS:
    out[f'com_error_{h}s_m'] = _median([x['forecast_com_error_m'].get(h) for x in lat])
    out[f'com_drift_{h}s_m'] = _median([x.get('forecast_com_drift_m', {}).get(h) for x in lat])
  sensors = sorted({s for x in lat for s in x['forecast_sensor_error']})
  out['sensor_error_1s'] = {s: _median([x['forecast_sensor_error'][s].get('1') for x in lat]) for s in sensors}
  out['train_wall_s'] = median_time([r['progress']['counters']['wall_s'] for r in runs]) if runs else None
  return out


def write(rows, recs, out, argv):
  head = [
    'model',
    'seeds',
    'median (s)',
    '/ limit',
    'latent seeds',
    's1 residual (cm)',
    's2 residual (% of range)',
    's2 on the step-mean strain (%)',
    *[f'COM forecast {h} s (cm)' for h in HORIZONS],
    *[f'COM drift {h} s (cm)' for h in HORIZONS[1:]],
    'sensors at 1 s (RMS)',
    'training (s)',
  ]
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  for r in rows:
    sens = ', '.join(f'{k} {fmt(v)}' for k, v in r['sensor_error_1s'].items()) or '–'
    s2, sm = r['strain_residual_of_range'], r['step_mean_strain_residual_of_range']
    cells = [
      r['model'],
      str(r['seeds']),
      fmt(r['time_to_goal_s']),
      fmt(r['limit_ratio']),
      str(r['latent_seeds']),
      cm(r['com_residual_m']),
      fmt(100 * s2, 0) if s2 is not None else '–',
      fmt(100 * sm, 0) if sm is not None else '–',
      *[cm(r[f'com_error_{h}s_m']) for h in HORIZONS],
      *[cm(r[f'com_drift_{h}s_m']) for h in HORIZONS[1:]],
      sens,
      fmt(r['train_wall_s'], 0),
    ]
    lines.append('| ' + ' | '.join(cells) + ' |')
  text = '\n'.join(lines)
  write_page(
    out,
    (
      '# The grounded latent beside the plain one\n\nMade by `'
      + command('benchmarks/latent.py', argv)
      + '` from the trial records in `docs/results/latent/` (grounded: `--preset cpu` and its variants) and '
      '`docs/results/bodies-plain/` (plain: `--preset cpu ground.on=false`), each trained from scratch on this '
      '2-core machine (one thread per trial, two side by side) and evaluated on 20 held-out sensor-noise seeds; '
      'medians over seeds. '
      + MEDIAN_NOTE
      + ' The latent columns are eval.json\'s `latent` (docs/agent.md, "The grounded physical block"): RMS '
      'residual of the affine fit of the true centre of mass on the filtered s1 over an episode, of the strain '
      'on s2 as a fraction of its range (the strain at the agent step, and beside it the strain averaged over the '
      "step's K control steps, what its mean readings carry; records made before it have none), the open-loop "
      'centre-of-mass forecast error from a posterior at 0.5 s '
      "(grounded: the model's own 0.1 m x s1; plain: s1 through the fit of the filtered episode), its drift (the "
      "error in the distance travelled since the forecast's start, whatever the filter's error there; records "
      'made before it have none), and the '
      "sensors' RMS forecast error at 1 s against the noisy readings (0.2 is the sensors' noise). \"latent "
      'seeds" counts the records that carry these figures (plain records made before them have none). '
      'Targets: s1 residual <= 1 cm, s2 <= 10%, forecast <= 1 cm at 1 s and <= 3 cm at 2 s, the gait no slower.'
    ),
    text,
    rows,
    recs,
  )
  return text


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = trial_parser(__doc__, 'latent', cpus=False)
  p.add_argument('--body', default='default')
  p.add_argument('--plain', default=os.path.join(ROOT, 'docs', 'results', 'bodies-plain'))
  p.add_argument('--plain-seeds', type=int, default=5, help="the plain model's seeds read from --plain")
  p.add_argument(
    '--variants',
    type=lambda x: x.split(','),
    help=f'tags of the grounded variants to run, comma-separated (default all: {[t for *_, t in VARIANTS]})',
  )
  p.add_argument('overrides', nargs='*')
  a = p.parse_args(argv)
  variants = [(name, plan(a, variant=v, tag=tag)) for name, v, tag in VARIANTS]
  run = [t for (_, _, tag), (_, ts) in zip(VARIANTS, variants) if a.variants is None or tag in a.variants for t in ts]
  try:
    if not a.table_only:
      run_phase(run, a.records, a.engine, a.address, method='agent', rerun_stale=a.rerun_stale)
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  plain = read_records(a.plain, plan(argparse.Namespace(**dict(vars(a), seeds=a.plain_seeds)), grounded=False))
  rows, recs = [row('plain (`cpu`)', list(plain.values()))], {f'plain/{k}': v for k, v in plain.items()}
  for name, trials in variants:
    grounded = read_records(a.records, trials)
    rows.append(row(name, list(grounded.values())))
    recs.update(grounded)
  print(write(rows, recs, a.out, argv))


if __name__ == '__main__':
  main()
