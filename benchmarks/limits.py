"""The schedule limit against stronger and independent searches, per shipped body.

  python benchmarks/limits.py [--bodies default,stiff_body] [--interfaces k10-continuous,k1-absolute,k10-absolute]
                              [--lanes 2] [--records docs/results/limits] [--out docs/results-limits.md] [--table-only]

For each body and interface (action repeat and gait phase; the agent's `k10-continuous` on every body by
default, the literal preset's `k1-absolute` and its repeat-10 counterpart on the default body), one trial:
- the receding-horizon search's convergence with budget: 48, 96 and 192 candidates (4 rounds, seed 0), 96
  being the limit before (`yardstick_s`);
- the limit (`limit.reference`, cached: `limit.strong`): the best of the receding search at twice the
  budget from 3 seeds, once with a terminal value, at repeat 1 with the absolute phase the repeat-10
  schedule replayed, then the whole-schedule polish of the best, and any learner's kept schedule that
  arrives earlier (each search's time in the record);
- an independent check: a second whole-schedule CMA-ES started from the strong limit's own schedule, with
  another seed and twice the step size. Target: it finds nothing more than 2% faster on every body.
Each trial writes a small record (--records, committed) and is skipped when its record exists, so a stop
loses only the trials in flight; --lanes runs that many trials side by side (one process each).
"""

import argparse
import concurrent.futures
import json
import multiprocessing
import os
import sys
import time

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import RERUN_STALE_HELP, ROOT, command, fmt, script
from bench.records import code_note, fresh
from bench.runner import code_version

RECORDS = os.path.join(ROOT, 'docs', 'results', 'limits')
OUT = os.path.join(ROOT, 'docs', 'results-limits.md')
BUDGETS = (48, 96, 192)
CHECK = dict(seed=1000, sigma0=0.2)
INTERFACES = ('k10-continuous', 'k1-absolute', 'k10-absolute')
TARGET = 0.98  # the check may be at most 2% faster than the limit


def load_limit_records(records=RECORDS):
  """Every record in a folder (none if it does not exist)."""
  out = []
  for f in sorted(os.listdir(records)) if os.path.isdir(records) else []:
    if f.endswith('.json'):
      with open(os.path.join(records, f)) as fh:
        out.append(json.load(fh))
  return out


def _usable(path, rerun_stale=False):
  """Whether a trial's record is there (and, with rerun_stale, made by this checkout's code)."""
  if not os.path.exists(path):
    return False
  with open(path) as f:
    return not rerun_stale or bool(fresh([json.load(f)])[0])


def interface(name):
  """'k10-continuous' -> (10, 'continuous'); anything else is one error."""
  k, _, phase = name.partition('-')
  if not (k.startswith('k') and k[1:].isdigit() and int(k[1:]) > 0 and phase in ('continuous', 'absolute')):
    raise SystemExit(f'error: interface {name!r} must look like k10-continuous or k1-absolute')
  return int(k[1:]), phase


def plan(bodies, interfaces):
  """(body, interface) trials: every body at the agent's interface, the others on the default body only."""
  out = []
  for name in interfaces:
    for body in bodies:
      if name == 'k10-continuous' or body == 'default':
        out.append((body, name))
  return out


def record_path(records, body, iface):
  return os.path.join(records, f'{body}__{iface}.json')


def trial(body, xml, iface, path):
  """One body and interface's searches; writes and returns its record."""
  from baselines import limit

  k, phase = interface(iface)
  src = None if body == 'default' else xml
  t = time.time()
  rec = dict(
    name=f'{body}/{iface}',
    body=body,
    xml=os.path.relpath(xml, ROOT),
    action_repeat=k,
    gait_phase=phase,
    code=code_version(),
    made=time.strftime('%Y-%m-%d %H:%M'),
    budgets=[],
  )
  for c in BUDGETS:
    t0 = time.time()
    r = limit.search(src, k, phase, candidates=c)
    rec['budgets'].append(dict(candidates=c, time_to_goal_s=r['time_to_goal_s'], wall_s=time.time() - t0))
  # The receding search the limit was before: its default budget, one seed.
  rec['yardstick_s'] = next(b['time_to_goal_s'] for b in rec['budgets'] if b['candidates'] == limit.CANDIDATES)
  st = limit.reference(src, k, phase)  # the limit: `strong`, cached (benchmarks/references.py ships it)
  rec.update(strong_s=st['time_to_goal_s'], searches=st['searches'], strong_wall_s=st['strong_wall_s'])
  if st['time_to_goal_s'] is not None:
    t0 = time.time()
    chk = limit.polish(st, src, seed=CHECK['seed'], sigma0=CHECK['sigma0'])
    rec.update(check_s=chk['time_to_goal_s'], check_evals=chk['polish_evals'], check_wall_s=time.time() - t0)
    rec['check_over_strong'] = chk['time_to_goal_s'] / st['time_to_goal_s']
  rec['trial_s'] = time.time() - t
  os.makedirs(os.path.dirname(path), exist_ok=True)
  tmp = path + '.tmp'
  with open(tmp, 'w') as f:
    json.dump(rec, f, indent=1)
  os.replace(tmp, path)
  return rec


def _search(rec, prefix):
  times = [s['time_to_goal_s'] for s in rec['searches'] if s['name'].startswith(prefix)]
  times = [x for x in times if x is not None]
  return min(times) if times else None


def table(recs, argv, page=None):
  order = {(b, i): n for n, (b, i) in enumerate((b, i) for i in INTERFACES for b in _body_order())}
  recs = sorted(recs, key=lambda r: order.get((r['body'], f'k{r["action_repeat"]}-{r["gait_phase"]}'), 1e9))
  lines = [
    '# The schedule limit against stronger and independent searches\n',
    f'Made by `{command("benchmarks/limits.py", argv)}` from the records in `docs/results/limits/` (one per body '
    'and interface; `python benchmarks/limits.py --table-only` rebuilds this page). Times to the 0.5 m goal in '
    's, each search on the true simulator from rest (`baselines/limit.py`). "receding": the limit before, one '
    'receding-horizon search (96 candidates, 4 rounds, one seed). "48 / 96 / 192": that search at each budget. '
    '"strong": the limit every `/ limit` in the tables divides by (`limit.reference`, `limit.strong`), the '
    'best of the receding '
    'search at 192 candidates from 3 seeds, once with a terminal value, at repeat 1 with the absolute phase '
    'the repeat-10 schedule replayed, then a whole-schedule CMA-ES polish of the best, and a schedule a learner '
    'found where it arrives earlier ("learners", `benchmarks/learned.py`, kept in `baselines/shipped/learned/`). '
    '"check": an independent '
    f"whole-schedule CMA-ES started from the strong limit's schedule (seed {CHECK['seed']}, step size "
    f"{CHECK['sigma0']} against the polish's 0.1); target: check / strong >= {TARGET} on every body (nothing "
    'more than 2% faster).\n',
    '| body | interface | receding | 48 / 96 / 192 candidates | receding x3 seeds (best) | terminal value | '
    'repeat-10 replayed | polish | learners | strong | check | check / strong | strong / receding | wall (s) |',
    '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|',
  ]
  for r in recs:
    budgets = ' / '.join(fmt(b['time_to_goal_s']) for b in r['budgets'])
    ratio = r.get('check_over_strong')
    met = '' if ratio is None else (' (met)' if ratio >= TARGET else ' (**missed**)')
    sy = None if None in (r['strong_s'], r['yardstick_s']) else r['strong_s'] / r['yardstick_s']
    lines.append(
      f'| {r["body"]} | k{r["action_repeat"]} {r["gait_phase"]} | {fmt(r["yardstick_s"])} | {budgets} | '
      f'{fmt(_search(r, "receding seed"))} | {fmt(_search(r, "receding, terminal"))} | '
      f'{fmt(_search(r, "repeat-10"))} | {fmt(_search(r, "whole-schedule"))} | {fmt(_search(r, "learners"))} | '
      f'{fmt(r["strong_s"])} | '
      f'{fmt(r.get("check_s"))} | {fmt(ratio, 3)}{met} | {fmt(sy, 3)} | {fmt(r["trial_s"], 0)} |'
    )
  note = code_note(recs, page=page)
  return '\n'.join(lines) + '\n' + (f'\n{note}\n' if note else '')


def _body_order():
  BODIES = script('bodies').BODIES

  return BODIES


def main(argv=None):
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--bodies', help='comma-separated shipped bodies (default: all)')
  p.add_argument('--interfaces', default=','.join(INTERFACES), help='comma-separated, e.g. k10-continuous')
  p.add_argument('--lanes', type=int, default=2, help='trials side by side')
  p.add_argument('--records', default=RECORDS)
  p.add_argument('--out', default=OUT)
  p.add_argument('--table-only', action='store_true')
  p.add_argument('--rerun-stale', action='store_true', help=RERUN_STALE_HELP)
  a = p.parse_args(argv)
  pick = script('bodies').bodies

  xmls = pick(a.bodies)
  ifaces = a.interfaces.split(',')
  for i in ifaces:
    interface(i)
  if not a.table_only:
    todo = [(b, i) for b, i in plan(list(xmls), ifaces) if not _usable(record_path(a.records, b, i), a.rerun_stale)]
    print(f'{len(todo)} trials to run', flush=True)
    ctx = multiprocessing.get_context('spawn')
    with concurrent.futures.ProcessPoolExecutor(max(1, a.lanes), mp_context=ctx) as pool:
      jobs = {pool.submit(trial, b, xmls[b], i, record_path(a.records, b, i)): (b, i) for b, i in todo}
      for job in concurrent.futures.as_completed(jobs):
        b, i = jobs[job]
        r = job.result()
        print(f'{b} {i}: receding {r["yardstick_s"]} strong {r["strong_s"]} check {r.get("check_s")}', flush=True)
  recs = load_limit_records(a.records)
  with open(a.out, 'w') as f:
    f.write(table(recs, [x for x in argv if x not in ('--table-only', '--rerun-stale')], a.out))
  print(f'wrote {a.out} ({len(recs)} records)')


if __name__ == '__main__':
  main()
