"""The rerun of what the shipped code did not make (`bench.records`, `benchmarks/results.py`)."""

import json
import os
import re
import subprocess

from benchmark_scripts import load

from bench.common import ROOT
from bench.runner import Trial, python

HEAD = subprocess.run(['git', 'rev-parse', 'HEAD'], cwd=ROOT, capture_output=True, text=True).stdout.strip()
OLD = '0' * 40  # a commit no history has: code other than this checkout's


def _set(path, **fields):
  with open(path) as f:
    d = json.load(f)
  with open(path, 'w') as f:
    json.dump(dict(d, **fields), f)


def test_a_record_this_code_did_not_make_is_rerun_only_on_request(tmp_path):
  from bench.records import run_phase

  # Each run writes how many runs came before it as its time, so a rerun shows.
  count = (
    'import json, os, sys; c = sys.argv[2]; n = int(open(c).read()) if os.path.exists(c) else 0; '
    "open(c, 'w').write(str(n + 1)); json.dump({'time_to_goal_s': float(n)}, open(sys.argv[1], 'w'))"
  )
  trial = Trial(
    'random/default/0',
    str(tmp_path / 'run'),
    python('-c', count, '{run}/eval.json', str(tmp_path / 'count'), '--xml', 'assets/crawler.xml'),
  )
  records, rec = str(tmp_path / 'records'), tmp_path / 'records' / 'random__default__0.json'
  time = lambda **kw: run_phase([trial], records, engine='serial', **kw)['random/default/0']['eval']['time_to_goal_s']
  assert time() == 0.0
  _set(rec, code=HEAD)  # made by this checkout's code: reused either way
  assert time(rerun_stale=True) == 0.0
  _set(rec, code=OLD)
  _set(tmp_path / 'run' / 'trial.json', code=OLD)  # its run directory too: it is set aside, not recorded again
  assert time() == 0.0  # reused while nobody asks for the rerun
  assert time(rerun_stale=True) == 1.0
  assert json.load(open(tmp_path / 'run.stale0' / 'eval.json')) == {'time_to_goal_s': 0.0}
  assert json.load(open(rec))['eval'] == {'time_to_goal_s': 1.0}


def test_the_plan_counts_each_stale_records_own_trial_time():
  results = load('results')
  line, stale, hours = results.plan_row('bodies', [('a', True, 100.0), ('b', False, 3600.0), ('c', False, None)])
  # c has no time: it counts as the page's median, (100 + 3600) / 2 s.
  assert stale == ['b', 'c'] and abs(hours - (3600 + 1850) / 3600) < 1e-12
  assert re.search(r'1 of +3 records .* 2 to rerun, ~1\.5 core-h', line)


def test_the_readme_page_keeps_two_days_of_this_codes_runs(tmp_path):
  results = load('results')
  made = lambda name, commit, day: (tmp_path / name).write_text(json.dumps(dict(commit=commit, made=f'{day} 10:00')))
  made('a.json', HEAD, '2026-12-20')
  made('old.json', OLD, '2026-12-01')
  assert results.readme_step(str(tmp_path), dry=True) == 'readme: one run of the README line from a fresh clone'
  made('b.json', HEAD, '2026-12-20')  # the same day twice is one day
  assert results.readme_step(str(tmp_path), dry=True).startswith('readme: one run')
  made('c.json', HEAD, '2026-12-21')
  assert results.readme_step(str(tmp_path)) == "readme: 2 days of this code's records; 1 older record(s) leave the page"
  assert sorted(os.listdir(tmp_path)) == ['a.json', 'b.json', 'c.json']


def test_the_audit_reads_the_records_its_page_is_made_of():
  results = load('results')
  page = results.pages()['peers']
  with open(os.path.join(ROOT, 'docs', page)) as f:
    text = f.read()
  got = results.audit(page)
  names = sorted(n for n, _, _ in got)
  want = sorted(
    f[: -len('.json')].replace('__', '/') for f in os.listdir(os.path.join(ROOT, 'docs', 'results', 'peers'))
  )
  assert names == want and all(s and s > 0 for _, _, s in got)
  k, n = map(int, re.search(r'Code: (?:all )?(\d+)(?: of (\d+))?', text).groups(default='0'))
  assert len(got) == (n or k)
  with open(os.path.join(ROOT, 'docs', page)) as f:
    assert f.read() == text  # the audit builds a scratch page, not this one
