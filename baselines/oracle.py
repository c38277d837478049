"""Oracle gait: CMA-ES over the gait parameters on the true simulator with clean sensors.

  python -m baselines.oracle [--xml FILE] [--logdir DIR] [--evals 400] [--seed 0]
Maximises the same episode return the agent gets, over one fixed gait held for the whole episode
(cf. Shen et al.'s optimal periodic control). Writes eval.json with the fields of agent.evaluate.
"""

import argparse
import json
import os
import time

import cma
import numpy as np

import crawler_env

# Episodes longer than this are already far from optimal (random gaits reach the goal in 1-4 s);
# cutting them keeps each evaluation cheap. The final gait is re-run with the full 200 s limit.
SEARCH_TIME_LIMIT = 20.0


def gait_from_unit(x, low, high):
  """[-1, 1]^d -> gait bounds, the same affine map the agent's actions go through."""
  return low + (np.clip(x, -1, 1) + 1) / 2 * (high - low)


def rollout(env, params):
  """Episode under a fixed gait: return, whether and when the goal was reached, mean speed."""
  env.reset()
  ret, ts = 0.0, None
  while ts is None or not ts.last():
    ts = env.step(params)
    ret += ts.reward
  t = env.physics.data.time
  success = bool(env.task.success)
  return dict(reached_goal=success, time_to_goal_s=float(t) if success else None,
              mean_speed_mps=float(env.physics.center_of_mass()[0] / t), episode_return=float(ret),
              episode_time_s=float(t))


def search(xml=None, evals=400, seed=0, popsize=12, sigma0=0.5):
  """CMA-ES maximising the clean-sensor episode return; returns the eval.json dict."""
  env = crawler_env.load(xml, sensor_noise=False, time_limit=SEARCH_TIME_LIMIT)
  spec = env.action_spec()
  low, high = spec.minimum, spec.maximum
  es = cma.CMAEvolutionStrategy(np.zeros(len(low)), sigma0,
                                dict(bounds=[-1, 1], popsize=popsize, seed=seed + 1, verbose=-9,
                                     maxfevals=evals))
  t0 = time.time()
  n = 0
  while not es.stop():
    xs = es.ask()
    es.tell(xs, [-rollout(env, gait_from_unit(x, low, high))['episode_return'] for x in xs])
    n += len(xs)
  best = gait_from_unit(es.result.xbest, low, high)
  final = rollout(crawler_env.load(xml, sensor_noise=False), best)
  return dict(final, method='oracle', xml=xml or 'default', gait_params_first=best.tolist(),
              gait_params_mean=best.tolist(), evaluations=n, search_wall_s=time.time() - t0,
              search_env_steps=None)


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--xml')
  p.add_argument('--logdir')
  p.add_argument('--evals', type=int, default=400)
  p.add_argument('--seed', type=int, default=0)
  a = p.parse_args(argv)
  out = search(a.xml, a.evals, a.seed)
  if a.logdir:
    os.makedirs(a.logdir, exist_ok=True)
    with open(os.path.join(a.logdir, 'eval.json'), 'w') as f:
      json.dump(out, f, indent=2)
  print(json.dumps({k: out[k] for k in ('reached_goal', 'time_to_goal_s', 'mean_speed_mps', 'episode_return',
                                        'gait_params_first', 'evaluations')}, indent=2))


if __name__ == '__main__':
  main()
