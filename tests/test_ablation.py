"""benchmarks/ablation.py: equal budgets across the switches, and its table."""

import argparse
import importlib

import pytest

from agent import run_dir
from pipeline.config import make_config

ablation = importlib.import_module('benchmarks.ablation')


def _cfg(row):
  return make_config('cpu60', ablation.overrides(row))


@pytest.mark.parametrize('row', list(ablation.ROWS))
def test_every_row_has_the_cpu_presets_budget(row):
  cfg, cpu = _cfg(row), make_config('cpu60')
  control = lambda c: (c.run.prefill + c.run.iterations * c.run.env_steps_per_iter) * c.world.action_repeat
  assert control(cfg) == control(cpu) == 26_000
  assert cfg.run.iterations * cfg.run.grad_steps_per_iter == 1_500
  assert (cfg.learner.deter, cfg.learner.batch, cfg.learner.seq_len) == (256, 16, 32)


def test_literal_row_and_single_switches():
  lit = _cfg('literal')
  assert (lit.world.action_repeat, lit.world.gait_phase, lit.learner.free_latent, lit.learner.model_input,
          lit.learner.kl) == (1, 'absolute', 0, 'force', 'paper')
  assert make_config('literal').world.action_repeat == 1 and make_config('literal').learner.kl == 'paper'
  one = _cfg('literal + GRU fed a')
  assert one.learner.model_input == 'action' and one.world.action_repeat == 1 and one.learner.kl == 'paper'
  proj = _cfg('project (cpu preset)')
  assert (proj.world.action_repeat, proj.world.gait_phase, proj.learner.free_latent, proj.learner.model_input,
          proj.learner.kl) == (10, 'continuous', 12, 'action', 'dreamer')


def test_table_medians_count_failures_as_slow(tmp_path):
  a = argparse.Namespace(root=str(tmp_path), seeds=3)
  base = tmp_path / 'default' / 'literal'
  for s, t in enumerate([5.0, None, 4.0]):
    d = str(base / f'seed{s}')
    run_dir.write_json(d, run_dir.EVAL, dict(time_to_goal_s=t))
    run_dir.write_json(d, run_dir.PROGRESS, dict(oracle_time_to_goal_s=4.0, counters=dict(env_steps=26_000, wall_s=60.0 + s),
                                                 first_near_oracle=dict(env_steps=9_000) if t == 4.0 else None))
  [row] = ablation.table(a)
  assert row['time_to_goal_s'] == 5.0 and row['oracle_ratio'] == 1.25 and row['seeds_reaching'] == 2
  assert row['env_steps_to_near_oracle'] == 9_000 and row['seeds_near_oracle'] == 1 and row['wall_s'] == 61.0
