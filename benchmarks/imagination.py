"""Does the world model know a faster gait when it sees one? On each body, the run's best checkpoint filters
its model on two episodes from the same noise seed, the body's schedule limit replayed open loop and the
agent's own gait, then predicts the reward open loop under each episode's own actions. A model that ranks
the limit's schedule below the agent's gait gives its actor no reason to look for it: the gap is the model's,
not the actor's.

  python benchmarks/imagination.py RUN [--xml BODY ...] [--seeds 5] [--start 0.3] [--steps 8]

Prints, per body: the true and the predicted reward summed over `--steps` agent steps from `--start` s, and
the travel toward the wall over them that the measured and the decoded TOF readings give (medians over
seeds), for the limit's schedule and for the agent. Prints, does not assert.
"""

import argparse
import os
import sys

import numpy as np

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import fmt, shipped_bodies
from pipeline import references
from pipeline.episodes import acting_batch
from pipeline.evaluation import load_run
from pipeline.forecast import open_loop
from rundir import RunError

SEED = 123  # the held-out seeds' first (crawler_env.protocol.HELD_OUT_SEED)


def play(view, policy, seed, n):
  """One episode of at most n agent steps: its steps (obs, prev_action) and the reward on arrival at each."""
  view.reseed(seed)
  obs = view.reset()
  steps, rewards = [dict(obs=obs, prev_action=np.zeros(view.act_dim))], [0.0]
  for i in range(n):
    action = np.asarray(policy(obs, i == 0), float)
    obs, r, done, _ = view.step(action)
    steps.append(dict(obs=obs, prev_action=action))
    rewards.append(float(r))
    if done:
      break
  return steps, np.array(rewards)


def forecast(agent, steps, i0, horizon, n_masses):
  """The model filtered (posterior mean) on steps 0..i0, then open loop (prior mean) under the recorded
  inputs of steps i0+1..i0+horizon (`pipeline.forecast.open_loop`): the reward decoded at each of those, and the
  travel toward the wall (m) that its decoded TOF readings give over the window (each step's last reading,
  mean over the masses)."""
  _, _, _, pred = open_loop(agent, [steps[: i0 + horizon + 1]], i0 + 1)
  tof = pred['tof'][0]
  return pred['reward'][0, i0 + 1 :], _distance(tof[i0], n_masses) - _distance(tof[i0 + horizon], n_masses)


def true_travel(steps, i0, horizon, n_masses):
  """The travel toward the wall (m) the measured TOF readings give over the same window."""
  at = lambda i: _distance(steps[i]['obs']['tof'], n_masses)
  return at(i0) - at(i0 + horizon)


def _distance(tof, n_masses):
  """A step's distance to the wall: its last reading, mean over the masses."""
  return float(np.asarray(tof).reshape(-1, n_masses)[-1].mean())


def body_row(run, xml, seeds, start_s, horizon):
  """{'limit': (true, predicted reward, true, predicted travel), 'agent': (...)}: medians over seeds of the
  summed rewards and the TOF travel over the window, or None where the body has no limit or an episode ends
  before the window does."""
  cfg, view, agent, *_ = load_run(run, xml, None, [], None, SEED)
  refs = references.for_run(cfg)
  i0 = int(round(start_s / view.dt))
  out = {}
  if refs.limit_s is None:
    return None
  schedule = [np.asarray(a, float) for a in refs.limit['schedule']]
  for name in ('limit', 'agent'):
    rows = []
    for s in seeds:
      if name == 'limit':
        it = iter(schedule)
        steps, rewards = play(view, lambda obs, first: next(it), s, len(schedule))
      else:
        act = acting_batch(agent, [s], width=1)  # the evaluation's deterministic agent for seed s
        steps, rewards = play(view, lambda obs, first: act([obs], first)[0], s, i0 + horizon)
      if len(steps) <= i0 + horizon:
        return None
      pred, travel = forecast(agent, steps, i0, horizon, view.n_masses)
      reward = rewards[i0 + 1 : i0 + horizon + 1].sum()
      rows.append((reward, pred.sum(), true_travel(steps, i0, horizon, view.n_masses), travel))
    out[name] = tuple(float(x) for x in np.median(rows, axis=0))
  return out


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('run')
  p.add_argument('--xml', nargs='*', help="bodies (default: the shipped ones of the run's segment count)")
  p.add_argument('--seeds', type=int, default=5)
  p.add_argument('--start', type=float, default=0.3, help='s of filtering before the open-loop window')
  p.add_argument('--steps', type=int, default=8, help='agent steps predicted open loop')
  a = p.parse_args(argv)
  bodies = {os.path.splitext(os.path.basename(x))[0]: x for x in a.xml} if a.xml else None
  if bodies is None:
    bodies = {k: v for k, v in shipped_bodies().items() if not k.startswith('crawler')}
  seeds = list(range(SEED, SEED + a.seeds))
  print(
    f'reward and TOF travel (cm) over {a.steps} agent steps from {a.start:g} s, medians over {len(seeds)} seeds, '
    'true / predicted open loop'
  )
  print('| body | limit: reward | limit: travel | agent: reward | agent: travel | model ranks the faster one first |')
  print('|---|---|---|---|---|---|')
  for body, xml in bodies.items():
    try:
      row = body_row(a.run, xml, seeds, a.start, a.steps)
    except RunError as e:  # e.g. another segment count: named, and the other bodies go on
      print(f'| {body} | does not fit this agent: {e} |||||')
      continue
    if row is None:
      print(f'| {body} | (no limit, or an episode shorter than the window) |||||')
      continue
    (lt, lp, lx, lxp), (at, ap, ax, axp) = row['limit'], row['agent']
    cells = [f'{fmt(lt)} / {fmt(lp)}', f'{fmt(100 * lx, 1)} / {fmt(100 * lxp, 1)}']
    cells += [f'{fmt(at)} / {fmt(ap)}', f'{fmt(100 * ax, 1)} / {fmt(100 * axp, 1)}']
    print(f'| {body} | ' + ' | '.join(cells) + f' | {"yes" if (lp > ap) == (lt > at) else "no"} |')


if __name__ == '__main__':
  main()
