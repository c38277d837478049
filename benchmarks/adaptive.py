"""One agent for a family of bodies, measured zero-shot on bodies it never saw.

  python benchmarks/adaptive.py [--seeds 3] [--preset family] [--family assets/families/crawler2.json] [--drawn 8]
                                [--held-out FAMILY]
                                [--root runs/adaptive] [--records docs/results/adaptive]
                                [--out docs/results-adaptive.md] [--phase train|all] [--engine auto|ray|serial]
                                [--table-only] [field=value ...]
Phase 1 trains the preset on the family, a body drawn per training episode (`train.py --preset P --seed S
bodies=FAMILY threads=1`). The held-out set: the four shipped hard bodies (soft_body, heavy_body,
sticky_ground, stiff_body), `grip_change` (the ground's grip halves mid-course) and `--drawn` bodies drawn on
the held-out stream of `--held-out` (default: the training family; written to assets/families/NAME_held_out/,
never drawn in training or selection), and the default body. A family trained under other ranges is so
measured on the same bodies as another. Their schedule limits are searched (or read from the cache) and shipped
in baselines/shipped/. Phase 2 evaluates each family agent's best checkpoint on each held-out body
(`evaluate.py RUN --xml BODY`: 20 held-out noise seeds, against that body's own limit), and beside it the
default-body specialists of the per-body benchmark (runs/bodies/default/cpu/seedS, where this disk has
them) and, for a shipped body, the specialist trained on it (its record in docs/results/bodies/). Every
finished trial leaves a record in --records; a rerun runs only what is missing. Prints, does not assert.
"""

import concurrent.futures
import fnmatch
import os
import sys

import numpy as np

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import bench.records as rec_mod
import rundir
from bench.common import ROOT, command, fmt, repo_path, shipped_bodies, trial_parser
from bench.records import limit_of, read_records, run_phase, write_page
from bench.runner import Trial, python, train_command
from crawler_env import family as fam
from crawler_env.agent_view import time_ratio
from crawler_env.stats import MEDIAN_NOTE, median_time

HARD = ('soft_body', 'heavy_body', 'sticky_ground', 'stiff_body')
SPECIALIST = 'cpu'  # the per-body benchmark's recipe, whose records hold each shipped body's specialist
FAMILY = os.path.join(ROOT, 'assets', 'families', 'crawler2.json')
TARGET_MEDIAN, TARGET_EACH, TARGET_DEFAULT = 1.3, 2.0, 1.25
BODIES_RECORDS = os.path.join(ROOT, 'docs', 'results', 'bodies')
SPECIALISTS = os.path.join(ROOT, 'runs', 'bodies', 'default', 'cpu')


def held_out_dir(family_path):
  stem = os.path.splitext(os.path.basename(family_path))[0]
  return os.path.join(os.path.dirname(family_path), f'{stem}_held_out')


def held_out(family_path, n, write=True):
  """{name: xml} of the held-out set: the hard bodies, grip_change, n drawn bodies, the default body. The
  drawn bodies' files are written where missing or stale; with write=False a missing or stale one is an
  error and nothing is written."""
  known = shipped_bodies()
  out = {b: known[b] for b in HARD}
  out['grip_change'] = known['grip_change']
  family = fam.Family.load(family_path)
  folder = held_out_dir(family_path)
  for k, params in enumerate(fam.held_out(family, n)):
    path = os.path.join(folder, f'drawn{k}.xml')
    fresh = family.text(params, path, f'Held-out body {k}: drawn on the held-out stream')
    text = None
    if os.path.isfile(path):
      with open(path) as f:
        text = f.read()
    if fresh != text:
      if not write:
        raise ValueError(f'{path} is missing or not what {family_path} draws: run benchmarks/adaptive.py')
      rundir.atomic_write(path, fresh)
    out[f'drawn{k}'] = path
  out['default'] = known['default']
  return out


def training_trials(a):
  fam_arg = repo_path(os.path.abspath(a.family))
  return [
    Trial(
      f'family/{a.preset}/{s}',
      os.path.join(a.root, 'family', a.preset, f'seed{s}'),
      train_command(a.preset, s, [f'bodies={fam_arg}'], a.overrides),
    )
    for s in range(a.seeds)
  ]


def evaluation_trials(a, bodies):
  """Each family agent on each held-out body, then each default-body specialist on this disk on each."""
  cmd = lambda xml: python('evaluate.py', '{in:src}', '--xml', repo_path(xml), '--out', '{run}', '--no-video')
  ours, theirs = [], []
  for body, xml in bodies.items():
    for s in range(a.seeds):
      src = os.path.join(a.root, 'family', a.preset, f'seed{s}')
      run_dir = os.path.join(a.root, 'heldout', body, f'seed{s}')
      ours.append(Trial(f'heldout/{body}/{a.preset}/{s}', run_dir, cmd(xml), dict(src=src)))
      if body != 'default':
        run_dir = os.path.join(a.root, 'zeroshot', body, f'seed{s}')
        theirs.append(Trial(f'zeroshot/{body}/{s}', run_dir, cmd(xml), dict(src=os.path.join(SPECIALISTS, f'seed{s}'))))
  return ours + theirs


def _references(xml, preset):
  """The body's oracle and limit at the preset's budgets (searched or cached), shipped with the package."""
  from baselines import cache
  from pipeline import references
  from pipeline.config import make_config

  cfg = make_config(preset, [f'xml={xml}'])
  refs = references.for_run(cfg)
  for kind, key in references.cache_keys(cfg):
    if not os.path.isfile(os.path.join(cache.SHIPPED_DIR, kind, key + '.json')):  # a shipped body's already is
      cache.ship(kind, key, repo_path(xml))
  return refs.limit_s


def ship_references(bodies, preset, workers=2):
  """{body: limit time} of every held-out body, two searches side by side."""
  with concurrent.futures.ProcessPoolExecutor(workers) as ex:
    futures = {b: ex.submit(_references, xml, preset) for b, xml in bodies.items()}
    return {b: f.result() for b, f in futures.items()}


def _runnable(trials, records, rerun_stale=False):
  """The trials that can run now: a record missing (`rec_mod.usable`) and the source agent's checkpoint on
  this disk."""
  return [
    t
    for t in trials
    if rec_mod.usable(records, t, rerun_stale) is None
    and os.path.isfile(os.path.join(t.inputs['src'], 'checkpoint.best.pt'))
  ]


def specialist(body, preset, seeds):
  """The median time of the per-body benchmark's specialists trained on body, from their records (None if none)."""
  times = []
  for s in range(seeds):
    r = rundir.read_json(BODIES_RECORDS, os.path.basename(rec_mod.record_path(BODIES_RECORDS, f'{body}/{preset}/{s}')))
    if r:
      times.append(r['eval']['time_to_goal_s'])
  return median_time(times) if times else None


def table(recs, bodies, preset, seeds, limits=None):
  """One row per held-out body with records, against the body's current limit (`limit_of`; limits: {body: s})."""
  rows = []
  for body in bodies:
    runs = [recs[n] for n in (f'heldout/{body}/{preset}/{s}' for s in range(seeds)) if n in recs]
    if not runs:
      continue
    lim = limits.get(body) if limits is not None else limit_of(runs[0])
    times = [r['eval']['time_to_goal_s'] for r in runs]
    med = median_time(times)
    adapt = [r['eval'].get('adaptation', {}) for r in runs]
    zs = [recs[n] for n in (f'zeroshot/{body}/{s}' for s in range(seeds)) if n in recs]
    zs_med = median_time([r['eval']['time_to_goal_s'] for r in zs]) if zs else None
    sp_med = specialist(body, SPECIALIST, seeds) if body in shipped_bodies() else None
    lat = [r['eval'].get('latent', {}) for r in runs]  # a body-identification head's errors, where it has one
    rows.append(
      dict(
        body=body,
        seeds=len(runs),
        limit_s=lim,
        time_to_goal_s=med,
        seed_times_s=times,
        limit_ratio=time_ratio(med, lim),
        worst_limit_ratio=time_ratio(None if None in times else max(times), lim),
        steps_to_adapt=median_time([x.get('steps_to_adapt_median') for x in adapt]) if adapt[0] else None,
        limit_steps_to_adapt=adapt[0].get('limit_steps_to_adapt'),
        zeroshot_seeds=len(zs),
        zeroshot_limit_ratio=time_ratio(zs_med, lim),
        specialist_limit_ratio=time_ratio(sp_med, lim),
        curves=[(x.get('t_s', []), x.get('speed_median_mps', [])) for x in adapt],
        reference_speed_mps=adapt[0].get('reference_speed_mps'),
        body_code_rms_1s=_median([x.get('body_code_rms', {}).get('1') for x in lat]),
        stiffness_code_error=_median([_link_code_error(x.get('body_code_abs_error', {})) for x in lat]),
      )
    )
  return rows


def _median(values):
  values = [v for v in values if v is not None]
  return float(np.median(values)) if values else None


def summary(rows, train):
  """The targets: the median and worst ratio over the 4 hard + drawn bodies, the default body's, training cost."""
  scored = [r for r in rows if r['body'] in HARD or r['body'].startswith('drawn')]
  ratios = [r['limit_ratio'] for r in scored]
  default = next((r for r in rows if r['body'] == 'default'), None)
  return dict(
    bodies=len(scored),
    median_limit_ratio=median_time(ratios),
    zeroshot_median_limit_ratio=median_time([r['zeroshot_limit_ratio'] for r in scored if r['zeroshot_seeds']]),
    worst_limit_ratio=None if None in ratios or not ratios else max(ratios),
    default_limit_ratio=default['limit_ratio'] if default else None,
    train_env_steps=median_time([r['progress']['counters']['env_steps'] for r in train]) if train else None,
    train_wall_s=median_time([r['progress']['counters']['wall_s'] for r in train]) if train else None,
    train_seeds=len(train),
  )


def _met(x, target):
  return 'not measured' if x is None else ('met' if x <= target else 'missed')


def _link_code_error(errors):
  """The link's code error: its stiffness, or its resonance where the family draws that instead."""
  return errors.get('stiffness_1', errors.get('resonance_1'))


def write(
  rows,
  summ,
  recs,
  out,
  argv,
  preset,
  records=os.path.join(ROOT, 'docs', 'results', 'adaptive'),
  family=FAMILY,
  drawn=None,
):
  head = [
    'held-out body',
    'limit (s)',
    'family agent (s)',
    'seeds (s)',
    '/ limit',
    'worst seed / limit',
    'agent steps to adapt',
    "limit's own",
    'default specialist zero-shot / limit',
    'specialist / limit',
  ]
  ident = any(r['body_code_rms_1s'] is not None for r in rows)
  if ident:
    head.append('body code error at 1 s (RMS; stiffness or resonance at 2 s)')
  lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
  for r in rows:
    med = fmt(r['time_to_goal_s']) if r['time_to_goal_s'] else 'fails'
    code = [f'{fmt(r["body_code_rms_1s"])} ({fmt(r["stiffness_code_error"])})'] if ident else []
    lines.append(
      '| '
      + ' | '.join(
        [
          r['body'],
          fmt(r['limit_s']) if r['limit_s'] else 'none',
          med,
          rec_mod.seed_times(r['seed_times_s']),
          fmt(r['limit_ratio']),
          fmt(r['worst_limit_ratio']),
          fmt(r['steps_to_adapt'], 0) if r['steps_to_adapt'] is not None else 'never',
          fmt(r['limit_steps_to_adapt'], 0),
          f'{fmt(r["zeroshot_limit_ratio"])} ({r["zeroshot_seeds"]} seeds)' if r['zeroshot_seeds'] else '–',
          fmt(r['specialist_limit_ratio']),
          *code,
        ]
      )
      + ' |'
    )
  s = summ
  lines += [
    '',
    f'- Held-out bodies scored ({s["bodies"]}: the 4 hard, the drawn): median / limit {fmt(s["median_limit_ratio"])} '
    f'(target <= {TARGET_MEDIAN}: {_met(s["median_limit_ratio"], TARGET_MEDIAN)}), worst {fmt(s["worst_limit_ratio"])} '
    f'(target every body <= {TARGET_EACH}: {_met(s["worst_limit_ratio"], TARGET_EACH)}).',
    f"- Beside it, the default body's specialists zero-shot on the same bodies: median / limit "
    f'{fmt(s["zeroshot_median_limit_ratio"])}.',
    f'- The default body: {fmt(s["default_limit_ratio"])} (target <= {TARGET_DEFAULT}: '
    f'{_met(s["default_limit_ratio"], TARGET_DEFAULT)}).',
    f'- Training ({s["train_seeds"]} seeds, median): {fmt(s["train_env_steps"], 0)} env steps, '
    f'{fmt(s["train_wall_s"], 0)} s of wall-clock on one core of this 2-core machine.',
  ]
  text = '\n'.join(lines)
  write_page(
    out,
    (
      f'# One agent for a family of bodies (`--preset {preset}`), zero-shot on held-out bodies\n\nMade by `'
      + command('benchmarks/adaptive.py', argv)
      + f'` from the trial records in `{repo_path(os.path.abspath(records))}/`. Each family agent trains from '
      f'scratch on `{repo_path(os.path.abspath(family))}` (a body drawn per training episode'
      + (
        ''
        if drawn is None or os.path.abspath(drawn) == os.path.abspath(family)
        else f'; the drawn held-out bodies come from `{repo_path(os.path.abspath(drawn))}`'
      )
      + '), then its best checkpoint (chosen on '
      'bodies drawn by the selection seeds) is evaluated on each held-out body with no fine-tuning: 20 held-out '
      "sensor-noise seeds, the median of the seeds' medians against that body's own schedule limit. "
      + MEDIAN_NOTE
      + ' "agent steps to adapt": the median seed\'s median episode, the agent steps (0.1 s) after which the '
      "crawler's speed over the last 0.5 s stays at >= 0.8x the limit's mean speed (`pipeline/adaptation.py`); "
      '"limit\'s own": the limit\'s replay measured the same way (its run-up from rest). The default-body '
      "specialists are the per-body benchmark's `default` agents, the specialist the one trained on that body."
    ),
    text,
    [{k: v for k, v in r.items() if k != 'curves'} for r in rows] + [dict(summary=summ)],
    recs,
  )
  return text


def figure(rows, path):
  """The median speed against time on each held-out body, each seed's curve, and the limit's mean speed."""
  import matplotlib

  matplotlib.use('Agg')
  import matplotlib.pyplot as plt

  n = len(rows)
  cols = 4
  fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(3.2 * cols, 2.4 * ((n + cols - 1) // cols)))
  for ax, r in zip(np.ravel(axes), rows):
    for s, (t, v) in enumerate(r['curves']):
      ax.plot(t, v, lw=1, label=f'seed {s}')
    if r['reference_speed_mps']:
      ref = r['reference_speed_mps']
      ax.axhline(ref, color='k', ls='--', lw=1, label='limit mean')
      ax.axhspan(0.8 * ref, ref, color='k', alpha=0.08)
    ax.set_title(f'{r["body"]} ({fmt(r["limit_ratio"])}x)', fontsize=9)
    ax.set_xlim(0, 6)
    ax.grid(alpha=0.3)
  np.ravel(axes)[0].legend(fontsize=7, loc='lower right')
  for ax in np.ravel(axes)[n:]:
    ax.axis('off')
  for ax in np.ravel(axes)[::cols]:
    ax.set_ylabel('speed (m/s)')
  fig.supxlabel(
    "time in the episode (s); speed over the last 0.5 s, median over the 20 noise seeds' episodes still running\n"
    "dashed: the limit's mean speed; grey: within 20% of it"
  )
  fig.tight_layout()
  os.makedirs(os.path.dirname(path), exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = trial_parser(__doc__, 'adaptive')
  p.add_argument('--preset', default='family', help='the recipe each family agent trains with (default family)')
  p.add_argument('--family', default=FAMILY)
  p.add_argument('--drawn', type=int, default=8)
  p.add_argument('--held-out', help='the family whose held-out stream draws the --drawn bodies (default --family)')
  p.add_argument('--figure', default=os.path.join(ROOT, 'docs', 'figures', 'adaptive', 'speed.png'))
  p.add_argument('--phase', default='all', choices=['train', 'all'], help='train: phase 1 only')
  p.add_argument(
    '--only', help="comma-separated trial-name patterns to run (e.g. 'heldout/*/cpu/2'); the table shows all"
  )
  p.add_argument('overrides', nargs='*', help='field=value for every training trial')
  a = p.parse_args(argv)
  a.held_out = a.held_out or a.family
  try:
    for path in (a.family, a.held_out):
      fam.Family.load(path)  # one clear error naming the field, before any training
  except fam.FamilyError as e:
    raise SystemExit(f'error: {e}') from None
  train = training_trials(a)
  bodies = held_out(a.held_out, a.drawn)
  evals = evaluation_trials(a, bodies)
  pick = lambda ts: [t for t in ts if not a.only or any(fnmatch.fnmatch(t.name, p) for p in a.only.split(','))]
  try:
    if not a.table_only:
      run_phase(
        pick(train), a.records, a.engine, a.address, a.cpus_per_trial, method='agent', rerun_stale=a.rerun_stale
      )
      if a.phase == 'all':
        todo = _runnable(pick(evals), a.records, a.rerun_stale)
        if todo:
          for body, lim in ship_references(bodies, a.preset).items():
            print(f'limit   {body}: {fmt(lim)} s', flush=True)
          run_phase(
            todo, a.records, a.engine, a.address, a.cpus_per_trial, method='zeroshot', rerun_stale=a.rerun_stale
          )
  except ConnectionError as e:
    raise SystemExit(f'error: {e}') from None
  recs = read_records(a.records, train + evals)
  rows = table(recs, list(bodies), a.preset, a.seeds)
  summ = summary(rows, [recs[t.name] for t in train if t.name in recs])
  if rows:
    figure(rows, a.figure)
  print(write(rows, summ, recs, a.out, argv, a.preset, a.records, a.family, a.held_out))


if __name__ == '__main__':
  main()
