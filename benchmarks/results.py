"""Every figure the README and docs/results.md quote, made by the shipped code: what is stale, and its rerun.

  python benchmarks/results.py --plan     # per quoted page: its records, how many this code made, the stale
                                          # ones and the core-hours their rerun takes (their own trial times)
  python benchmarks/results.py --check    # exit 1 when a quoted page holds a record this code did not make
  python benchmarks/results.py [--pages bodies,compare-equal] [--engine auto|ray|serial] [--address HOST:PORT]
                                          # rerun the stale trials, then rebuild every page and the README's block

The quoted pages are docs/results.md's sections (`benchmarks/summary.py`), each made by the command its
"Made by" names. The audit builds each page from its records into a scratch folder (its own command, which runs
nothing) and reads which of its records this checkout's code made (`bench.records.fresh`: the record's commit,
and its producers unchanged since). The rerun runs each stale page's command with --rerun-stale, so that a
trial whose record this code did not make runs again and its record is replaced as it lands: a stop loses at
most the trials in progress, and the next call goes on from there (commit docs/results/ as records land). The
README run (`benchmarks/readme.py`, a fresh clone of HEAD: commit first) is made once per call while its page
has fewer than two of this code's records made on different days; the other records then leave the page
(git's history keeps them). Prints; --check's exit status is its answer.
"""

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import ROOT, script
from bench.records import AUDIT

# The order a rerun takes: the limits first (every other page divides by them), the README run last.
ORDER = ('limits', 'bodies', 'latent', 'compare-equal', 'adaptive', 'ablation', 'peers', 'readme')
README_RUNS = 2  # records of this code, on different days, that the README run's page needs


def pages():
  """{short name: page file} of the pages docs/results.md quotes, in ORDER."""
  quoted = [page for _, page, _ in script('summary').SECTIONS]
  name = lambda page: page[len('results-') : -len('.md')]
  return {name(p): p for p in sorted(quoted, key=lambda p: ORDER.index(name(p)) if name(p) in ORDER else len(ORDER))}


def page_command(page):
  """The page's "Made by" command as an argument list (python benchmarks/X.py ...)."""
  made, _, _ = script('summary').page_parts(page)
  if not made:
    raise SystemExit(f'error: docs/{page} names no "Made by" command')
  return shlex.split(made)


def run_form(cmd):
  """A page's command as a rerun: what runs trials, the stale ones too."""
  return [c for c in cmd if c != '--table-only'] + ['--rerun-stale']


def audit(page):
  """[(record name, made by this code, trial seconds)] of the records the page is made of, its command run
  with --table-only into a scratch page (the docs/ page is left as it is)."""
  cmd = page_command(page)
  with tempfile.TemporaryDirectory(prefix='crawler-audit-') as tmp:
    log, out = os.path.join(tmp, 'audit.jsonl'), os.path.join(tmp, page)
    args = [c for c in cmd[2:] if c != '--table-only']
    args = [a for i, a in enumerate(args) if a != '--out' and (i == 0 or args[i - 1] != '--out')]
    env = dict(os.environ, **{AUDIT: log}, MUJOCO_GL=os.environ.get('MUJOCO_GL', 'egl'))
    run = subprocess.run(
      [sys.executable, os.path.join(ROOT, cmd[1]), *args, '--table-only', '--out', out],
      cwd=ROOT,
      env=env,
      capture_output=True,
      text=True,
    )
    if run.returncode:
      raise SystemExit(f'error: {" ".join(cmd)} failed:\n{run.stderr[-2000:]}')
    lines = [json.loads(x) for x in open(log)] if os.path.isfile(log) else []
  mine = [x for x in lines if x['page'] == os.path.abspath(out)]
  if not mine:
    raise SystemExit(f'error: {" ".join(cmd)} reported no records for docs/{page}')
  return [tuple(r) for r in mine[-1]['records']]


def plan_row(name, records):
  """(line of the plan, stale names, core-hours): a record without a trial time counts as the page's median."""
  stale = [(n, s) for n, ok, s in records if not ok]
  known = [s for _, _, s in records if s]
  typical = statistics.median(known) if known else 0.0
  hours = sum(s if s else typical for _, s in stale) / 3600
  k = len(records) - len(stale)
  line = f"{name:14s} {k:4d} of {len(records):4d} records this code's; {len(stale):4d} to rerun, ~{hours:.1f} core-h"
  if name == 'readme':
    line += f' (the README run: {max(0, README_RUNS - k)} more run(s) of {README_RUNS} on different days)'
  return line, [n for n, _ in stale], hours


def readme_step(records_dir, dry=False):
  """The README run's page: one more run while it has fewer than README_RUNS of this code's records made on
  different days; with enough, the other records leave the folder. Returns what it did."""
  from bench.records import fresh

  recs = {}
  for f in sorted(os.listdir(records_dir)):
    with open(os.path.join(records_dir, f)) as fh:
      recs[f] = json.load(fh)
  ok = dict(zip(recs, fresh(list(recs.values()))))
  days = {recs[f]['made'][:10] for f in recs if ok[f]}
  if len(days) < README_RUNS:
    today = time.strftime('%Y-%m-%d')
    if today in days:
      return f'readme: a record of this code made today; the next run on another day ({len(days)} of {README_RUNS})'
    if not dry:
      subprocess.run([sys.executable, os.path.join(ROOT, 'benchmarks', 'readme.py')], cwd=ROOT, check=True)
    return 'readme: one run of the README line from a fresh clone'
  gone = [f for f in recs if not ok[f]]
  if not dry:
    for f in gone:
      os.remove(os.path.join(records_dir, f))
  return f"readme: {len(days)} days of this code's records; {len(gone)} older record(s) leave the page"


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--plan', action='store_true', help='print what is stale and what its rerun takes, run nothing')
  p.add_argument('--check', action='store_true', help='exit 1 where a quoted page holds a stale record')
  p.add_argument('--pages', help=f'comma-separated short names to rerun (default all: {",".join(ORDER)})')
  p.add_argument('--engine', default='auto', choices=['auto', 'ray', 'serial'])
  p.add_argument('--address', help='Ray cluster address (default: a local Ray)')
  a = p.parse_args(argv)
  quoted = pages()
  chosen = a.pages.split(',') if a.pages else list(quoted)
  unknown = [n for n in chosen if n not in quoted]
  if unknown:
    raise SystemExit(f'error: unknown page(s) {unknown}; choose from {list(quoted)}')
  total, stale_pages = 0.0, []
  for name in chosen:
    line, stale, hours = plan_row(name, audit(quoted[name]))
    print(line, flush=True)
    if a.plan and stale:
      print('  ' + ', '.join(stale[:12]) + (f', ... ({len(stale) - 12} more)' if len(stale) > 12 else ''))
    total += hours
    if stale:
      stale_pages.append(name)
  print(f'stale: {len(stale_pages)} of {len(chosen)} pages, ~{total:.1f} core-hours of trials', flush=True)
  if a.check:
    return 1 if stale_pages else 0
  if a.plan or not stale_pages:
    return 0
  for name in stale_pages:
    cmd = page_command(quoted[name])
    if name == 'readme':
      print(readme_step(os.path.join(ROOT, 'docs', 'results', 'readme')), flush=True)
      subprocess.run([sys.executable, os.path.join(ROOT, cmd[1]), *cmd[2:]], cwd=ROOT, check=True)
      continue
    run = run_form(cmd)
    if name != 'limits':  # its searches run in its own lanes
      run += ['--engine', a.engine] + (['--address', a.address] if a.address else [])
    print(f'rerun   {name}: {" ".join(run)}', flush=True)
    subprocess.run([sys.executable, os.path.join(ROOT, run[1]), *run[2:]], cwd=ROOT, check=True)
    subprocess.run([sys.executable, os.path.join(ROOT, cmd[1]), *cmd[2:]], cwd=ROOT, check=True)  # its page
  subprocess.run([sys.executable, os.path.join(ROOT, 'benchmarks', 'summary.py')], cwd=ROOT, check=True)
  return 0


if __name__ == '__main__':
  sys.exit(main())
