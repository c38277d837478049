"""Committed trial records: the few kB a finished benchmark trial leaves in docs/results/, so that a
rerun, in this clone or a fresh one, reuses every trial made by the same command on the same compiled
body and runs only the missing ones (compare.py and ablation.py share them)."""

import functools
import hashlib
import json
import os
import re
import subprocess

import numpy as np

import rundir
from baselines import cache
from bench.common import ROOT
from bench.runner import TRIAL_INFO, code_version, iter_trials
from crawler_env import rollout
from crawler_env.agent_view import LIMIT_MILESTONES, time_ratio
from crawler_env.stats import median_time
from pipeline.config import make_config

# Config fields a record's stored config may name that the code no longer has: each with the value the code
# now always computes with (a record made at another value ran an idea since removed: it is no current work),
# and fields renamed into a group. A field added later takes its default, which must reproduce what ran before.
# None: any value (a field read only with its switch on, the switch named beside it).
REMOVED = dict(
  fused=True,
  compile=False,
  return_norm_decay=0.99,
  act='actor',
  plan_horizon=None,
  plan_candidates=None,
  plan_rounds=None,
  plan_elites=None,
  actor_ema=0.0,
  imitate=0.0,
  imitate_space=None,
  adv_scale='batch',
  act_latent='sample',
  explore_episodes=0.0,
  body_replay=0.0,
  # The filter form, its F2 scale, and the learned position gain the Kalman filter replaced (docs/history.md).
  **{'ground.form': 'light', 'ground.f2_scale': None, 'ground.position_gain': 0.1},
)
RENAMED = dict(
  ground='ground.on',
  position_gain='ground.position_gain',
  start_offsets='ground.start_offsets',
  start_steps='ground.start_steps',
  imu_physics='ground.imu_physics',
  imu_form='ground.imu_form',
  imu_spring='ground.imu_spring',
  strain_unit='ground.strain_unit',
  f2_scale='ground.f2_scale',
)
# A grounded config without `ground.form` that names one of these ran the filter form: the old flat fields
# (before the group) or the group before `ground.form` came, both with an F2 scale, which today's has not.
FILTER_ERA = ('ground', 'f2_scale', 'ground.f2_scale')
# A body is named by the key's body_hash (the compiled body, or the family file's text), not by its path.
BODY_FIELDS = ('xml', 'bodies')


def canonical(flat):
  """A flat config (field: value) as the work it names, in today's field names, or None where it ran an idea
  the code no longer has: renamed fields mapped, removed fields dropped at the value the code now computes
  with, the body's path and (with the ground block off) the group's fields left out."""
  out = {}
  on = bool(flat.get('ground.on', flat.get('ground', False)))
  for k, v in flat.items():
    name = RENAMED.get(k, k)
    if name.startswith('ground.') and not on:
      continue  # the group's fields mean nothing with it off
    if name in REMOVED:
      if v != REMOVED[name] and REMOVED[name] is not None:
        return None
      continue
    out[name] = v
  # recurrent_in was the GRU's input projection; the code now sizes it as `hidden`.
  if 'recurrent_in' in out and out.pop('recurrent_in') != out.get('hidden'):
    return None
  if on and 'ground.form' not in flat and any(k in flat for k in FILTER_ERA):
    return None
  for k in BODY_FIELDS:
    out.pop(k, None)
  return out


# What counts as the same code: the paths a record's figures depend on. Every record: the world, its protocol
# and the references' searches (WORLD). The agent's (train.py, evaluate.py): also the learner and its wiring
# (LEARNER). A peer's (`-m baselines.sb3`, `-m baselines.dreamerv3`): its own module, not the agent's.
WORLD = (
  'crawler_env',
  'assets',
  'rundir',
  'baselines/__init__.py',
  'baselines/cache.py',
  'baselines/limit.py',
  'baselines/oracle.py',
  'baselines/shipped',
)
LEARNER = ('agent', 'pipeline', 'train.py', 'evaluate.py')
PEERS = ('baselines/sb3.py', 'baselines/dreamerv3.py')
WITHIN = 1.5  # the milestone the tables count env steps to: the first evaluation within 1.5x of the limit


def seed_times(times):
  """A table cell of each seed's time to goal."""
  return ', '.join('fails' if t is None else f'{t:.2f}' for t in times)


WHERE = ('--accelerator',)  # a trial command's options that pick a device, left out of its key


def overrides_of(cmd):
  """train.py's field=value items of a command: bare, not a flag's value (a peer's `--set name=value` is its
  own)."""
  return [c for i, c in enumerate(cmd) if '=' in c and not c.startswith('-') and not (i and cmd[i - 1] == '--set')]


def trial_key(trial):
  """What makes a record reusable: the trial's command (budget, seed, body path), the compiled body it ran on
  and, for a training trial, the flat config its preset and overrides resolve to, which the record keeps
  (so a record resolves by what it ran, not by a preset's name)."""
  cmd = list(trial.cmd[1:])
  for flag in WHERE:  # where a trial ran is not what it computed: the record says where
    while flag in cmd:
      i = cmd.index(flag)
      del cmd[i : i + 2]
  key = dict(cmd=' '.join(cmd), body_hash=_body_hash(trial.cmd))
  if '--preset' in trial.cmd:
    preset = trial.cmd[trial.cmd.index('--preset') + 1]
    over = [c for c in overrides_of(trial.cmd) if '{' not in c]
    key['config'] = make_config(preset, over).flat()
  return key


def _body_hash(cmd):
  """The compiled body a command names (--xml), or the text of its body family (bodies=FILE)."""
  path = lambda p: p if os.path.isabs(p) else os.path.join(ROOT, p)
  if '--xml' in cmd:
    return cache.model_hash(rollout.physics_for(path(cmd[cmd.index('--xml') + 1])))
  family = next(c.split('=', 1)[1] for c in cmd if c.startswith('bodies='))
  with open(path(family), 'rb') as f:
    return 'family-' + hashlib.sha256(f.read()).hexdigest()[:16]


def same_work(a, b):
  """Whether two record keys name the same work: the same body and command and, for a training trial, the
  same config (`canonical`), whatever preset and overrides spelled it."""
  if a.get('body_hash') != b.get('body_hash') or ('config' in a) != ('config' in b):
    return False
  if 'config' not in a:
    return a['cmd'] == b['cmd']
  plain = lambda key: [
    c for c in re.sub(r'--preset \S+ ?', '', key['cmd']).split() if c not in overrides_of(key['cmd'].split())
  ]
  ca, cb = canonical(a['config']), canonical(b['config'])
  return ca is not None and ca == cb and plain(a) == plain(b)


def record_path(records, name):
  return os.path.join(records, name.replace('/', '__') + '.json')


def curve(method, run):
  """(env steps, time to goal or nan, wall-clock s) of a trial's evaluations during training: the agent's
  metrics.csv, every other learner's progress.json (empty for a method that does not train)."""
  if method in ('agent', 'adapt'):
    rows = rundir.eval_rows(run)
    x, y = rundir.eval_times(run, rows)
    return x, y, np.array([float(r['wall_s']) for r in rows], float)
  ev = (rundir.read_json(run, rundir.PROGRESS) or {}).get('evaluations', [])
  return (
    np.array([e['env_steps'] for e in ev], float),
    np.array([np.nan if e['time_to_goal_s'] is None else e['time_to_goal_s'] for e in ev], float),
    np.array([e.get('wall_s', np.nan) for e in ev], float),
  )


def limit_of(rec):
  """The current schedule limit's time (s) for the body, interface and limit budgets a record's trial ran
  at (the shipped or cached `limit.reference`; None where it is not stored: nothing is searched here). The
  tables divide by it, not by the limit the trial itself was measured against, so every row of every table
  shares one yardstick however old its record."""
  from pipeline import references

  cmd = rec['key']['cmd'].split()
  over = overrides_of(cmd)
  if any(c.startswith('bodies=') for c in cmd):
    return None  # a family has no one body
  xml = cmd[cmd.index('--xml') + 1] if '--xml' in cmd else ''
  if '--gait-phase' in cmd:  # baselines.limit, baselines.oracle: their interface flags
    over += [f'gait_phase={cmd[cmd.index("--gait-phase") + 1]}']
  if '--action-repeat' in cmd:
    over += [f'action_repeat={cmd[cmd.index("--action-repeat") + 1]}']
  stored = rec['key'].get('config')
  try:
    if stored is not None:  # what the trial ran, whatever its preset's name was
      cfg = make_config()
      known = cfg.flat()
      cfg.set(**{k: v for k, v in (canonical(stored) or {}).items() if k in known}, xml=xml)
    else:  # a record from before records kept their config, or a peer's (the agent's interface)
      preset = cmd[cmd.index('--preset') + 1] if '--preset' in cmd else 'cpu'
      cfg = make_config(preset, [*over, f'xml={xml}'])
  except (ValueError, KeyError, TypeError, rundir.RunError):
    return None
  return references.limit_s(cfg, compute=False)


def milestone(rec, limit_s, factor=WITHIN):
  """The record's first evaluation within factor x limit_s, from its curve: {env_steps, wall_s} (wall_s
  None where the record's curve has no wall-clock and its own milestone is not that evaluation), or None."""
  c = rec.get('curve') or {}
  if not limit_s:
    return None
  walls = c.get('wall_s') or [None] * len(c.get('env_steps', []))
  for x, t, w in zip(c.get('env_steps', []), c.get('time_to_goal_s', []), walls):
    if t is not None and t <= factor * limit_s + 1e-9:
      if w is None:
        name = next((k for k, v in LIMIT_MILESTONES.items() if v == factor), None)
        own = rec.get('progress', {}).get(name) or {}
        w = own.get('wall_s') if own.get('env_steps') == x else None
      return dict(env_steps=x, wall_s=w)
  return None


def make_record(trial, method):
  """The small, committed summary of a finished trial: its eval summary (per-episode times, not
  traces), milestones and counters, its evaluation curve, and how long the trial ran."""
  ev = dict(rundir.read_json(trial.run_dir, rundir.EVAL))
  ev.pop('schedule', None)
  if 'xml' in ev and '--xml' in trial.cmd:  # the body as the command names it: a worker's copy is gone
    ev['xml'] = trial.cmd[trial.cmd.index('--xml') + 1]
  family = next((c.split('=', 1)[1] for c in trial.cmd if c.startswith('bodies=')), None)
  if ev.get('bodies') and family:  # likewise the family file
    ev['bodies'] = family
  if 'all_episodes' in ev:
    ev['episode_times_s'] = [e['time_to_goal_s'] for e in ev.pop('all_episodes')]
  progress = dict(rundir.read_json(trial.run_dir, rundir.PROGRESS) or {})
  progress.pop('evaluations', None)
  x, y, w = curve(method, trial.run_dir)
  info = rundir.read_json(trial.run_dir, TRIAL_INFO) or {}
  return dict(
    name=trial.name,
    key=trial_key(trial),
    code=info.get('code') or code_version(),  # the commit the trial started from (older trials: now)
    eval=ev,
    progress=progress,
    trial_s=info.get('seconds'),
    curve=dict(
      env_steps=x.tolist(),
      time_to_goal_s=[None if not np.isfinite(v) else float(v) for v in y],
      wall_s=[None if not np.isfinite(v) else float(v) for v in w],
    ),
  )


def read_record(records, trial):
  """The trial's record if it exists and was made by the same command on the same body, else None
  (saying why when one is there but cannot be used)."""
  path = record_path(records, trial.name)
  if not os.path.isfile(path):
    return None
  try:
    with open(path) as f:
      rec = json.load(f)
    rec['eval'], rec['key']
  except (OSError, ValueError, KeyError, TypeError) as e:
    print(
      f'record  {trial.name}: {os.path.relpath(path, ROOT)} is truncated or not a record ({e}); rerunning', flush=True
    )
    return None
  if not same_work(rec['key'], trial_key(trial)):
    print(f'record  {trial.name}: made with another preset, budget or body; rerunning', flush=True)
    return None
  return rec


def usable(records, trial, rerun_stale=False):
  """read_record, and with rerun_stale None where this checkout's code did not make the record (`fresh`)."""
  rec = read_record(records, trial)
  return None if rec is None or (rerun_stale and not fresh([rec])[0]) else rec


def read_records(records, trials):
  """{name: record} of the trials with a usable record (runs nothing)."""
  return {t.name: r for t in trials if (r := read_record(records, t)) is not None}


def set_aside_if_stale(trial, code=False):
  """A finished run directory with no record is reused only if its trial.json names this trial's work (and,
  with code, was made by this checkout's code, `fresh`); another one (or one from before keys were kept
  there) is renamed aside, so the trial runs again instead of turning an old run into a new record."""
  info = rundir.read_json(trial.run_dir, TRIAL_INFO) or {}
  if 'key' in info and same_work(info['key'], trial_key(trial)):
    if not code or fresh([info])[0]:
      return False
  n = 0
  while os.path.exists(f'{trial.run_dir}.stale{n}'):
    n += 1
  os.rename(trial.run_dir, f'{trial.run_dir}.stale{n}')
  print(
    f'stale   {trial.name}: {os.path.relpath(trial.run_dir, ROOT)} was made by other work; kept as .stale{n}',
    flush=True,
  )
  return True


def run_phase(trials, records, engine='auto', address=None, cpus_per_trial=1, method=None, rerun_stale=False):
  """Runs the trials without a usable record and writes a record for each as it finishes; returns
  {name: record}. A trial's method (for its curve) is the first part of its name unless given. rerun_stale:
  a record (or finished run) that this checkout's code did not make (`fresh`) counts as missing; it stays
  in place until its trial's new record replaces it, so a stop loses at most the trials in progress."""
  have, todo = {}, []
  for t in trials:
    rec = usable(records, t, rerun_stale)
    if rec is not None:
      have[t.name] = rec
    else:
      if t.finished():
        set_aside_if_stale(t, code=rerun_stale)
      todo.append(t)
  by_name = {t.name: t for t in todo}
  # Each record is written as its trial ends, so a stop in the middle keeps every finished one.
  for name, status, detail in iter_trials(todo, engine, address, cpus_per_trial, cwd=ROOT):
    print(f'{status:8s} {name}: {detail}', flush=True)
    t = by_name[name]
    if t.finished():
      rec = make_record(t, method or t.name.split('/')[0])
      info = rundir.read_json(t.run_dir, TRIAL_INFO) or {}
      rundir.write_json(t.run_dir, TRIAL_INFO, dict(info, key=rec['key']))
      rundir.write_json(records, os.path.basename(record_path(records, t.name)), rec)
      have[t.name] = rec
  print(f'records {len(have)} of {len(trials)} trials ({len(trials) - len(todo)} reused)', flush=True)
  return have


def seed_cells(runs, oracle_s=None, limit_s=None):
  """What every table says of a row's seeds: the median of their final times (failures ranked last), its
  ratios to the references, each seed's time and how many arrive, and the median of their robustness
  figures over the records that have one (robust_seeds of them: records made before it have none)."""
  times = [r['eval']['time_to_goal_s'] for r in runs]
  med = median_time(times)
  robust = [r['eval']['robust_time_to_goal_s'] for r in runs if 'robust_time_to_goal_s' in r['eval']]
  return dict(
    robust_time_to_goal_s=median_time(robust),
    robust_seeds=len(robust),
    time_to_goal_s=med,
    oracle_ratio=time_ratio(med, oracle_s),
    limit_ratio=time_ratio(med, limit_s),
    seed_times_s=times,
    seeds_reaching=sum(t is not None for t in times),
    seeds=len(runs),
  )


def robust_cell(row):
  """A table cell of a row's robustness figure: '–' where no record has one."""
  if not row['robust_seeds']:
    return '–'
  t = row['robust_time_to_goal_s']
  cell = 'fails' if t is None else f'{t:.2f}'
  return cell if row['robust_seeds'] == row['seeds'] else f'{cell} ({row["robust_seeds"]}/{row["seeds"]} seeds)'


def reached(milestones, field):
  """The median seed's counter at a milestone, a seed that never got there ranked last (None: the median
  seed never did, or a seed's counter is unknown: a record made before its curve kept the wall-clock)."""
  if any(m and m.get(field) is None for m in milestones):
    return None
  return median_time([m[field] if m else None for m in milestones])


def write_page(out, heading, table, rows, recs):
  """A benchmark's page: its heading paragraph, the table and the trial time; its rows as JSON beside it."""
  total, side_by_side, _ = trial_minutes(recs)
  note = code_note(recs.values(), page=out)
  with open(out, 'w') as f:
    f.write(
      f'{heading}\n\n{table}\n\nTrial time: {total:.0f} min summed, {side_by_side:.0f} min two side by side.\n'
      + (f'\n{note}\n' if note else '')
    )
  rundir.write_json(os.path.dirname(os.path.abspath(out)), os.path.basename(out)[:-3] + '.json', rows)


def producers(rec):
  """The paths a record's figures depend on: WORLD, and LEARNER or the peer's module its command runs (a
  record that names no command: LEARNER; a README run's, `benchmarks/readme.py`: also the install's
  pyproject.toml)."""
  key = rec.get('key')
  cmd = key.get('cmd', '') if isinstance(key, dict) else ''
  module = re.match(r'-m baselines\.(\w+)', cmd)
  if module is None:
    return (*WORLD, *LEARNER, *(('pyproject.toml',) if 'commit' in rec else ()))
  path = f'baselines/{module[1]}.py'
  return (*WORLD, path) if path in PEERS else WORLD


def latent_at(ev, *path):
  """The figure at path in an eval.json's `latent` (None where the run measured none)."""
  v = ev.get('latent') or {}
  for k in path:
    v = v.get(k) if isinstance(v, dict) else None
  return v


def made_by(rec):
  """The commit a record's trial started from ('' where it names none; a README run's record says commit)."""
  return rec.get('code') or rec.get('commit') or ''


def _git(root, *a):
  return subprocess.run(['git', *a], cwd=root, capture_output=True, text=True)


@functools.lru_cache(maxsize=None)
def _git_out(root, *a):
  """(status, stdout) of a git query, asked once per process: a page's records share a few commits and producer
  sets, and a history does not change under a running benchmark's feet."""
  run = _git(root, *a)
  return run.returncode, run.stdout.strip()


def fresh(recs, root=ROOT):
  """Per record, whether this checkout's code made it: its commit is in this history, had no uncommitted
  changes, and its producers are unchanged from it to HEAD. None for every record outside git."""
  made = [(made_by(r), producers(r)) for r in recs]
  head = _git_out(str(root), 'rev-parse', 'HEAD')
  if head[0]:
    return [None] * len(made)
  same = lambda c, p: (
    bool(c) and not c.endswith('+') and _git_out(str(root), 'diff', '--quiet', c, head[1], '--', *p)[0] == 0
  )
  return [same(c, p) for c, p in made]


AUDIT = 'CRAWLER_RECORDS_AUDIT'  # a file: each page build appends its records' freshness (`benchmarks/results.py`)


def code_note(recs, root=ROOT, page=None):
  """A page's sentence on the code its records were made by: how many by this checkout's (`fresh`), and when
  the rest were made ('' outside git or without records). With the environment's AUDIT file set, the page
  (its path) and each record's name, freshness and trial time (a README run's: its total) are appended to it as
  one JSON line."""
  recs = list(recs)
  ok = fresh(recs, root)
  if page and os.environ.get(AUDIT):
    line = dict(
      page=os.path.abspath(page),
      records=[[r.get('name'), k, r.get('trial_s') or r.get('total_s')] for r, k in zip(recs, ok)],
    )
    with open(os.environ[AUDIT], 'a') as f:
      f.write(json.dumps(line) + '\n')
  made = [(made_by(r), producers(r)) for r in recs]
  lasts = {_git_out(str(root), 'log', '-1', '--format=%cs %h', '--', *p)[1] for p in {p for _, p in made}}
  if not made or '' in lasts:  # outside git
    return ''
  date = {
    c: _git_out(str(root), 'log', '-1', '--format=%cs', c)[1] for c in {c for c, _ in made if c and not c.endswith('+')}
  }
  old = [date[c] for (c, _), k in zip(made, ok) if c and not k and date.get(c)]
  n, k = len(made), sum(ok)
  lost = sum(bool(c) and not c.endswith('+') and not date[c] for c, _ in made)  # a commit this history lacks
  dirty = sum(c.endswith('+') for c, _ in made)
  unnamed = sum(not c for c, _ in made)
  what = "this checkout's world (`bench.records.WORLD`) and learner (the agent's `LEARNER`, a peer's own module)"
  if k == n:
    return f"Code: all {n} records were made by {what}, unchanged since each record's commit."
  d, h = max(lasts).split()
  parts = [f'{len(old)} at commits from {min(old)} to {max(old)}' if old else '']
  parts += [f'{lost} at commits not in this history' if lost else '']
  parts += [f'{dirty} with uncommitted changes' if dirty else '']
  parts += [f'{unnamed} before records named their commit' if unnamed else '']
  return (
    f"Code: {k} of {n} records were made by {what}, unchanged since each one's commit; the other {n - k} by "
    f'code that differs from it (last changed at {h}, {d}) and were not rerun since: '
    f"{'; '.join(p for p in parts if p)}. Their figures are that code's."
  )


def trial_minutes(recs, parallel=2):
  """(sum of the records' trial times, that sum over `parallel` side-by-side slots) in minutes, and how
  many records carry no time."""
  secs = [r.get('trial_s') for r in recs.values()]
  total = sum(s for s in secs if s is not None) / 60
  return total, total / parallel, sum(s is None for s in secs)
