"""The README's results table and docs/results.md are what the record-made pages give, and the README stays a
front door."""

import os
import re
import subprocess
import sys

from benchmark_scripts import load

summary = load('summary')

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_readme_block_and_results_page_are_what_the_pages_give():
  r = subprocess.run(
    [sys.executable, 'benchmarks/summary.py', '--check'], cwd=ROOT, capture_output=True, text=True, timeout=120
  )
  assert r.returncode == 0, r.stderr
  with open(summary.README) as f:
    readme = f.read()
  block = readme.split(summary.BEGIN, 1)[1].split(summary.END, 1)[0]
  rows = [line for line in block.splitlines() if line.startswith('| ') and not line.startswith('| |')]
  assert 1 <= len(rows) <= 10


def test_a_row_is_the_pages_figure():
  """The default body's row quotes the bodies page's median and ratio, as that page's table shows them."""
  made, table, code = summary.page_parts('results-bodies.md')
  default = next(line for line in table if line.startswith('| default |')).split(' | ')
  row = next(r for what, r, page in summary.readme_rows() if what.startswith('Default body'))
  assert row.startswith(f'{default[1]} s = {default[5]}x the limit') and made.startswith('python benchmarks/bodies.py')
  assert code.startswith('Code: ')


def test_the_front_door_is_short_and_its_two_commands_come_first():
  with open(summary.README) as f:
    lines = f.read().splitlines()
  assert len(lines) <= 150
  commands = [i for i, line in enumerate(lines) if line.startswith('python3 -m venv .venv')]
  assert len(commands) == 2 and max(commands) < 40
  with open(summary.RESULTS) as f:
    assert len(f.read().splitlines()) <= 250
  assert not re.search(r'results-adaptive-\w', ' '.join(lines))  # one page for the family agent
