"""benchmarks/learning.py --step-cost: the world-model step of each variant, timed alternately."""

import argparse
import re

import pytest
from benchmark_scripts import load

learning = load('learning')


def test_a_revision_git_does_not_know_is_one_clear_error():
  with pytest.raises(SystemExit, match='--against no-such-rev: fatal'):
    learning._loop_at('no-such-rev')


def test_step_cost_prints_a_row_per_variant_against_the_plain_model(capsys):
  learning.main_step_cost(argparse.Namespace(steps=2, against='HEAD', overrides=[]))
  rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith('| ') and 'ms' not in r]
  assert [r.split(' | ')[0] for r in rows] == [
    '| plain (ground.on=false)',
    '| grounded (default)',
    "| grounded, HEAD's fused loop",
  ]
  cells = [re.findall(r'[-+]?\d+\.\d+%?', r) for r in rows]
  assert all(len(c) == 3 and float(c[0]) > 0 and float(c[1]) > 0 for c in cells)
  assert cells[0][2] == '+0.0%'
