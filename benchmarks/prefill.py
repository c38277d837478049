"""How far random gaits carry each body: the prefill's choice between the gait box and its corners.

  python benchmarks/prefill.py [--preset cpu] [--episodes 8] [--bodies default,sticky_ground,...]
For every shipped body: training episodes (the preset's training world: process noise, its time limit
and goal) under random gaits, drawn uniformly in the box or at its corners (`prefill_gaits`), new every
agent step or held for 1 s; the median centre-of-mass travel and return over the episodes. A body the
replay never sees move gives the model nothing to learn a gait from (docs/agent.md).
"""

import argparse
import os
import sys

import numpy as np
import torch

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from agent.agent import random_actions
from bench.common import fmt, shipped_bodies
from crawler_env.agent_view import AgentView
from pipeline.config import PREFILL_MODES, make_config


def travel(world, draw, hold, episodes, seed=0):
  """(distances m, returns) of `episodes` training episodes under random gaits held `hold` agent steps."""
  rng = torch.Generator().manual_seed(seed)
  view = AgentView(world, seed=seed, train=True, record=False)
  dist, rets = [], []
  for _ in range(episodes):
    view.reset()
    x0, ret, done, steps = view.physics.center_of_mass()[0], 0.0, False, 0
    while not done:
      if steps % hold == 0:
        a = random_actions(PREFILL_MODES[draw], 1, view.act_dim, view.phase_dims, generator=rng)[0].numpy()
      _, r, done, _ = view.step(a)
      ret, steps = ret + r, steps + 1
    dist.append(view.physics.center_of_mass()[0] - x0)
    rets.append(ret)
  return np.array(dist), np.array(rets)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--preset', default='cpu')
  p.add_argument('--episodes', type=int, default=8)
  p.add_argument('--bodies', help='comma-separated names (default: every shipped body)')
  a = p.parse_args(argv)
  known = shipped_bodies()
  names = a.bodies.split(',') if a.bodies else sorted(known)
  print('| body | draw | held | travel (m, median) | min-max (m) | return (median) |')
  print('|---|---|---|---|---|---|')
  for name in names:
    world = make_config(a.preset, [f'xml={known[name]}']).world
    for draw in PREFILL_MODES:
      for hold, label in ((1, '0.1 s'), (10, '1 s')):
        d, r = travel(world, draw, hold, a.episodes)
        span = f'{fmt(d.min())}-{fmt(d.max())}'
        print(f'| {name} | {draw} | {label} | {fmt(np.median(d))} | {span} | {fmt(np.median(r), 1)} |')


if __name__ == '__main__':
  main()
