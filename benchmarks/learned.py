"""Does a learner beat the schedule limit? Its fastest held-out episode replayed open loop, then polished.

  python benchmarks/learned.py RUN [RUN ...] [--xml BODY] [--records docs/results/limits/learned]
                               [--out docs/results-limits-learned.md] [--table-only]

A trained agent's eval.json names its held-out seeds and each one's time. Its fastest episode is played
again (deterministic: the same seed gives the same episode), and the gait actions it took are replayed open
loop in the limit's simulator from rest (`limit.play`). The sensors' noise does not move the body and the
evaluation has no process noise, so a deterministic episode is one open-loop schedule of the limit's own
interface: one its searches could have found. The replay is then polished by the limit's whole-schedule
CMA-ES (`limit.polish`). Target (a limit that holds): no learner's schedule, replayed or polished, is more
than 2% under the limit. Each run leaves a record (--records, committed), skipped when it exists. A
polished schedule faster than the body's limit is kept (baselines/shipped/learned/, committed) and
`limit.reference` folds it in: the limit is the fastest schedule known, whoever found it.
"""

import argparse
import os
import sys
import time

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import rundir
from bench.common import ROOT, command, fmt, repo_path, script
from bench.runner import code_version

RECORDS = os.path.join(ROOT, 'docs', 'results', 'limits', 'learned')
OUT = os.path.join(ROOT, 'docs', 'results-limits-learned.md')
TARGET = 0.98  # as the limit's own check: at most 2% faster


def read_eval(run):
  """A run's eval.json (one error if it has none, or a broken one)."""
  ev = rundir.read_json(run, rundir.EVAL)
  if ev is None:
    raise SystemExit(f'error: {run}: no {rundir.EVAL}; evaluate the run first (evaluate.py RUN)')
  return ev


def fastest(ev, run):
  """(time, seed) of the fastest held-out episode in an eval.json that reached the goal."""
  timed = [(e['time_to_goal_s'], s) for e, s in zip(ev['all_episodes'], ev['seeds']) if e['time_to_goal_s']]
  if not timed:
    raise SystemExit(f'error: {run}: no held-out episode reached the goal; nothing to replay')
  return min(timed)


def play_episode(run, xml, seed, which='best'):
  """The run's checkpoint `which` on one held-out seed, played again: (the Episode, its gait actions in
  [-1, 1]^d per agent step, the run's config)."""
  from crawler_env import gait
  from pipeline import evaluation

  cfg, view, agent, *_ = evaluation.load_run(run, xml, None, [], which, seed)
  (ep,) = evaluation.run_batch(agent, [view], [seed], None, None)
  # from_unit's inverse (the actor's tanh keeps every action inside the box, where it is exact)
  return ep, [gait.to_unit(g, view.low, view.high).tolist() for g in ep.gaits], cfg


def trial(run, xml, path):
  """One run's record: its fastest episode replayed and polished, against the body's limit."""
  from baselines import limit
  from crawler_env import crawler, rollout
  from pipeline import references

  t0 = time.time()
  ev = read_eval(run)
  t_eval, seed = fastest(ev, run)
  ep, actions, cfg = play_episode(run, xml, seed, ev.get('checkpoint', 'best').split()[0])
  t_agent = ep.summary['time_to_goal_s']
  k, phase = cfg.world.action_repeat, cfg.world.gait_phase
  body = cfg.world.xml or None
  sim = limit.Sim(rollout.physics_for(body), phase)
  sim.goal = cfg.world.goal
  ok, steps, _ = limit.play(sim, actions, k)
  replay_s = round(steps * crawler.CONTROL_TIMESTEP, 6) if ok else None
  lim = references.limit_s(cfg, compute=False)
  rec = dict(
    run=repo_path(os.path.abspath(run)),
    xml=repo_path(body) if body else 'default',
    action_repeat=k,
    gait_phase=phase,
    seed=seed,
    eval_s=t_eval,
    agent_s=t_agent,
    replay_s=replay_s,
    limit_s=lim,
    code=code_version(),
    made=time.strftime('%Y-%m-%d %H:%M'),
  )
  if replay_s is not None:
    res = dict(time_to_goal_s=replay_s, schedule=actions, action_repeat=k, gait_phase=phase, goal_m=cfg.world.goal)
    pol = limit.polish(res, body)
    rec.update(polished_s=pol['time_to_goal_s'], polish_evals=pol['polish_evals'], schedule=pol['schedule'])
  for name in ('replay_s', 'polished_s'):
    rec[name.replace('_s', '_over_limit')] = rec[name] / lim if rec.get(name) and lim else None
  rec['goal_m'] = cfg.world.goal
  rec['trial_s'] = time.time() - t0
  rundir.write_json(os.path.dirname(path), os.path.basename(path), rec)
  return rec


def _body(rec):
  """A record's body as limit.reference takes it (None: the default body)."""
  return None if rec['xml'] == 'default' else os.path.join(ROOT, rec['xml'])


def fold(rec, name):
  """Keeps a record's polished schedule in baselines/shipped/learned/ where it beats the body's limit today,
  so `limit.reference` is that schedule from then on. Returns its time where kept, else None."""
  from baselines import limit

  body, k, phase = _body(rec), rec['action_repeat'], rec['gait_phase']
  now = limit.reference(body, k, phase, compute=False)
  if not rec.get('polished_s') or now is None or now['time_to_goal_s'] is None:
    return None
  from crawler_env.crawler import GOAL_DISTANCE

  if rec['polished_s'] >= now['time_to_goal_s'] or abs(rec.get('goal_m', GOAL_DISTANCE) - GOAL_DISTANCE) > 1e-12:
    return None
  return limit.learn(body, k, phase, rec['schedule'], name[: -len('.json')], shipped=True)


def limit_now(rec):
  """The body's limit today (with every kept learner's schedule folded in), or None where none is stored."""
  from baselines import limit

  r = limit.reference(_body(rec), rec['action_repeat'], rec['gait_phase'], compute=False)
  return r and r['time_to_goal_s']


def record_name(run, xml=None):
  """A record's file name: the run's path under runs/ (and the body, when --xml moves it)."""
  rel = os.path.relpath(os.path.abspath(run), os.path.join(ROOT, 'runs'))
  name = rel.replace(os.sep, '__')
  return name + (f'__on__{os.path.splitext(os.path.basename(xml))[0]}' if xml else '') + '.json'


def page(recs, argv, out, now=None):
  """The page; now: {run: the body's limit today}, where a kept schedule has moved it."""
  now = now or {}
  lines = [
    '# Learners against the schedule limit\n',
    f'Made by `python benchmarks/learned.py RUN` for each run below (`{command("benchmarks/learned.py", argv)}` '
    'rebuilds the page from the records in `docs/results/limits/learned/`). '
    "Each trained agent's fastest held-out episode (the seed in its eval.json), played again, and its gait "
    "actions replayed open loop in the limit's simulator from rest, then polished by the limit's whole-schedule "
    f'CMA-ES. Target: replayed and polished / limit >= {TARGET} on every body (no learner more than 2% under '
    'the limit it was measured against, "limit then"). A polished schedule faster than the limit is kept '
    '(`baselines/shipped/learned/`) and `limit.reference` folds it in: "limit now" is the limit every table '
    'divides by today. Times to the 0.5 m goal in s.\n',
    '| run | body | seed | evaluated | replayed open loop | polished | limit then | replayed / limit | '
    'polished / limit | limit now |',
    '|---|---|---|---|---|---|---|---|---|---|',
  ]
  for r in sorted(recs, key=lambda r: (r['xml'], r['run'])):
    lines.append(
      f'| {r["run"]} | {r["xml"]} | {r["seed"]} | {fmt(r["eval_s"])} | {fmt(r["replay_s"])} | '
      f'{fmt(r.get("polished_s"))} | {fmt(r["limit_s"])} | {fmt(r["replay_over_limit"])} | '
      f'{fmt(r.get("polished_over_limit"))} | {fmt(now.get(r["run"], r["limit_s"]))} |'
    )
  under = [r for r in recs if any(x and x < TARGET for x in (r['replay_over_limit'], r.get('polished_over_limit')))]
  lines.append(
    f'\nTarget {"missed" if under else "met"}: '
    + (
      ', '.join(f'{r["xml"]} ({fmt(r["polished_over_limit"])})' for r in under) + ' under the limit by more than 2%.'
      if under
      else 'no learner more than 2% under the limit.'
    )
  )
  below = [r for r in recs if _under(r, now.get(r['run'], r['limit_s']))]
  lines.append(
    'Against the limit now (each schedule under the limit then is kept and folded in): '
    + (', '.join(f'{r["run"]} under it by more than 2%' for r in below) if below else 'none more than 2% under it.')
  )
  text = '\n'.join(lines) + '\n'
  with open(out, 'w') as f:
    f.write(text)
  return text


def _under(rec, lim):
  """Whether the record's replayed or polished schedule is more than 2% under lim."""
  return bool(lim) and any(x and x / lim < TARGET for x in (rec['replay_s'], rec.get('polished_s')))


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('runs', nargs='*', help='trained agent run directories (each with eval.json)')
  p.add_argument('--xml', help="the body (default: each run's own)")
  p.add_argument('--records', default=RECORDS)
  p.add_argument('--out', default=OUT)
  p.add_argument('--table-only', action='store_true')
  a = p.parse_args(argv)
  if not a.table_only:
    for run in a.runs:
      path = os.path.join(a.records, record_name(run, a.xml))
      if os.path.isfile(path):
        print(f'skip    {run}: {repo_path(path)} exists', flush=True)
        continue
      r = trial(run, a.xml, path)
      print(
        f'ok      {run}: replayed {fmt(r["replay_s"])} s, polished {fmt(r.get("polished_s"))} s, '
        f'limit {fmt(r["limit_s"])} s',
        flush=True,
      )
  names = sorted(f for f in os.listdir(a.records) if f.endswith('.json')) if os.path.isdir(a.records) else []
  recs = script('limits').load_limit_records(a.records)
  for name, r in zip(names, recs):
    t = None if a.table_only else fold(r, name)
    if t is not None:
      print(f'kept    {r["run"]}: {fmt(t)} s, under the limit; the limit from now on', flush=True)
  now = {r['run']: limit_now(r) for r in recs}
  print(page(recs, [x for x in argv if x not in a.runs and x != '--table-only'] + ['--table-only'], a.out, now))


if __name__ == '__main__':
  main()
