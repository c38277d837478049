"""Oracle gait: CMA-ES with restarts over one fixed gait on the true simulator, clean sensors.

  python -m baselines.oracle [--xml FILE] [--logdir DIR] [--objective time|return] [--evals 600]
  python -m baselines.oracle --baseline centre|random [--env-steps 26000] [--seed N] [--logdir DIR]
`time` (default) minimises the time to the goal (a gait that fails within 20 s scores 20 s plus
20 s per goal length left); `return` maximises the paper's episode return, as the agent's reward
does (cf. Shen et al.'s optimal periodic control). Writes eval.json with the fields of every
other method's evaluation.
"""

import argparse
import dataclasses
import json
import time

import cma
import numpy as np

import crawler_env
import rundir
from baselines import cache
from crawler_env import gait, protocol, rollout
from crawler_env.agent_view import MILESTONES, AgentView, WorldConfig, run_episode, time_ratio
from crawler_env.stats import median_index

SEARCH_TIME_LIMIT = rollout.TRAIN_TIME_LIMIT
RESTARTS = 3  # search's default (its source is in the cache key, so it keeps its literal)
OBJECTIVES = ('time', 'return')


def episode(xml, params, numerics=None, time_limit=None):
  """A deterministic episode under one fixed gait, through the same AgentView as every learner
  (clean sensors): the eval.json summary fields."""
  world = WorldConfig(xml=xml or '', time_limit=time_limit or WorldConfig.time_limit)
  view = AgentView(world, seed=0, sensor_noise=False, numerics=numerics)
  action = gait.to_unit(params, view.low, view.high)
  return run_episode(view, lambda obs, first: action).summary


def _cma(f, dim, x0, evals, seed, sigma0, popsize):
  es = cma.CMAEvolutionStrategy(
    x0, sigma0, dict(bounds=[-1, 1], popsize=popsize, seed=seed, verbose=-9, maxfevals=evals, tolfun=1e-4)
  )
  while not es.stop():
    xs = es.ask()
    es.tell(xs, [f(x) for x in xs])
  return es.result.xbest, es.result.fbest, es.result.evaluations


def search(
  xml=None, evals=600, seed=0, objective='time', restarts=3, popsize=12, sigma0=0.5, numerics=None, fixed=None
):
  """CMA-ES over the gait box in [-1, 1] coordinates, `restarts` runs from random starts (the first from
  the box centre) sharing the budget; returns the eval.json dict of the best gait.

  fixed: gait parameters held at a value by name (e.g. a pure sine: dict(A0=0, A2=0, B1=0, B2=0)).
  """
  if objective not in OBJECTIVES:
    raise ValueError(f'objective must be one of {OBJECTIVES}, got {objective!r}')
  physics = rollout.physics_for(xml, **(numerics or {}))
  low, high = physics.body.gait_bounds()
  names = gait.names(gait.n_harmonics_of(len(low)), physics.body.n_act)
  fixed = fixed or {}
  unknown = set(fixed) - set(names)
  if unknown:
    raise ValueError(f'fixed names {sorted(unknown)} are not gait parameters {names}')
  free = [i for i, n in enumerate(names) if n not in fixed]
  base = gait.to_unit([fixed.get(n, 0.0) for n in names], low, high)

  def full(x):
    u = base.copy()
    u[free] = x
    return gait.from_unit(u, low, high)

  t0 = time.time()
  if objective == 'time':
    f = lambda x: rollout.fail_score(*rollout.time_to_goal(physics, full(x), bounds=(low, high)))
  else:
    f = lambda x: -episode(xml, full(x), numerics, SEARCH_TIME_LIMIT)['episode_return']
  rng = np.random.default_rng(seed)
  best_x, best_f, n = None, np.inf, 0
  for r in range(restarts):
    x0 = np.zeros(len(free)) if r == 0 else rng.uniform(-0.8, 0.8, len(free))
    x, fx, used = _cma(f, len(free), x0, max(evals // restarts, popsize), seed + 1 + r, sigma0, popsize)
    n += used
    if fx < best_f:
      best_x, best_f = x, fx
  best = full(best_x)
  out = episode(xml, best, numerics)
  return dict(
    out,
    method='oracle' if objective == 'time' else f'oracle_{objective}',
    xml=xml or 'default',
    objective=objective,
    evaluations=n,
    search_wall_s=time.time() - t0,
    restarts=restarts,
    oracle_time_to_goal_s=out['time_to_goal_s'],
    oracle_ratio=time_ratio(out['time_to_goal_s'], out['time_to_goal_s']),
  )


def fixed_gait_baselines(
  xml=None,
  method='random',
  env_steps=26_000,
  seed=0,
  oracle_s=None,
  limit_s=None,
  eval_every=None,
  eval_time_limit=20.0,
  final_episodes=protocol.FINAL_EPISODES,
  final_time_limit=None,
):
  """The references a learner must beat, as trials: `centre`, the gait box's centre held fixed, or
  `random`, uniform random gaits tried one 20 s training episode each (an episode that reaches the goal
  costs its length) until env_steps control steps are spent. Random gaits go through the one protocol:
  every eval_every control steps (default env_steps / 20) the fastest gait so far is the policy evaluated
  on the selection seeds; the reported figure is the chosen gait on held-out seeds. Returns (eval.json
  dict, progress dict with the milestones in env steps)."""
  physics = rollout.physics_for(xml)
  bounds = physics.body.gait_bounds()
  world = WorldConfig(xml=xml or '', time_limit=eval_time_limit)
  t0 = time.time()
  progress = dict(dict.fromkeys(MILESTONES), evaluations=[])
  current = dict(gait=rollout.box_centre(bounds))
  unit = lambda g: gait.to_unit(g, *bounds)
  policy = lambda obs, first: np.tile(unit(current['gait']), (len(obs), 1))
  chosen = dict(gait=current['gait'], env_steps=0)
  if method == 'centre':
    used = 0
  elif method == 'random':
    select = protocol.Selection(protocol.policy_evaluator(world, policy, oracle_s, limit_s))
    every = eval_every or max(env_steps // 20, 1)
    rng_gaits = rollout.random_gaits(max(env_steps // 50, 1), bounds, seed)
    best_t, used, next_eval, current['gait'] = np.inf, 0, every, rng_gaits[0]

    def evaluation(steps):
      _, st, _, better = select(steps)
      protocol.note(progress, st, oracle_s, limit_s, env_steps=steps, wall_s=time.time() - t0)
      if better:
        chosen.update(gait=current['gait'], env_steps=steps)

    for g in rng_gaits:
      if used >= env_steps:
        break
      t, _ = rollout.time_to_goal(physics, g)
      used += int(round((t if t is not None else SEARCH_TIME_LIMIT) / 0.01))
      if t is not None and t < best_t:
        best_t, current['gait'] = t, g
      while used >= next_eval:
        evaluation(next_eval)
        next_eval += every
    if not progress['evaluations'] or progress['evaluations'][-1]['env_steps'] < used:
      evaluation(used)
  else:
    raise ValueError(f'method must be centre or random, got {method!r}')
  current['gait'] = chosen['gait']
  final_world = dataclasses.replace(world, time_limit=final_time_limit or WorldConfig.time_limit)
  seeds, results, st = protocol.final(protocol.policy_evaluator(final_world, policy, oracle_s, limit_s), final_episodes)
  robust = protocol.robustness(
    protocol.policy_evaluator(final_world, policy, oracle_s, limit_s, robust=True), seeds, limit_s
  )
  med = st['time_to_goal_s']
  out = dict(
    results[median_index(results)],
    **st,
    method=method,
    xml=xml or 'default',
    env_steps=used,
    reached_goal=med is not None,
    mean_speed_mps=st['median_speed_mps'],
    oracle_time_to_goal_s=oracle_s,
    oracle_ratio=time_ratio(med, oracle_s),
    limit_ratio=time_ratio(med, limit_s),
    checkpoint=f'gait at {chosen["env_steps"]} env steps',
    checkpoint_env_steps=chosen['env_steps'],
    seeds=seeds,
    **robust,
  )
  return out, dict(progress, oracle_time_to_goal_s=oracle_s, limit_time_to_goal_s=limit_s, env_steps=used)


def search_code():
  """The version of the oracle's search code (cache.code_version), in its cache key."""
  return cache.code_version(search, _cma, episode, rollout.fail_score, *cache.physics_code())


def body_key(physics, evals, seed):
  """Identifies a compiled body (includes and numerics resolved), the search budget and the search code."""
  return f'{cache.model_hash(physics)}-e{evals}-s{seed}-c{search_code()}'


def reference(xml=None, evals=600, seed=0, numerics=None):
  """The speed oracle's eval dict for a body, cached on disk by the compiled model and budget."""
  key = body_key(rollout.physics_for(xml, **(numerics or {})), evals, seed)
  return cache.cached('oracle', key, lambda: search(xml, evals, seed, numerics=numerics))


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--xml')
  p.add_argument('--logdir')
  p.add_argument('--objective', choices=OBJECTIVES, default='time')
  p.add_argument('--evals', type=int, default=600, help='search budget (--baseline: of the oracle it is put against)')
  p.add_argument('--restarts', type=int, default=RESTARTS)
  p.add_argument('--seed', type=int, default=0)
  p.add_argument(
    '--baseline',
    choices=['centre', 'random'],
    help='instead of the search: the box centre, or the best random gait within --env-steps',
  )
  p.add_argument('--env-steps', type=int, default=26_000)
  p.add_argument('--eval-every', type=int, help='control steps between evaluations (default --env-steps / 20)')
  p.add_argument('--limit-s', type=float, help="the body's schedule limit, for the random gaits' milestones")
  p.add_argument('--final-time-limit', type=float, help="s; the final evaluation's episodes (default the world's)")
  a = p.parse_args(argv)
  progress = None
  try:
    if a.baseline:
      oracle_s = reference(a.xml, a.evals)['time_to_goal_s']
      out, progress = fixed_gait_baselines(
        a.xml, a.baseline, a.env_steps, a.seed, oracle_s, a.limit_s, a.eval_every, final_time_limit=a.final_time_limit
      )
    elif a.objective == 'time' and a.restarts == RESTARTS:  # the reference search: cached, as every yardstick is
      out = reference(a.xml, a.evals, a.seed)
    else:
      out = search(a.xml, a.evals, a.seed, a.objective, a.restarts)
  except crawler_env.CrawlerModelError as e:
    raise SystemExit(f'error: {e}') from None
  if a.logdir:
    if progress is not None:
      rundir.write_json(a.logdir, rundir.PROGRESS, progress)
    rundir.write_json(a.logdir, rundir.EVAL, out)
  print(
    json.dumps(
      {
        k: out.get(k)
        for k in (
          'reached_goal',
          'time_to_goal_s',
          'oracle_ratio',
          'mean_speed_mps',
          'episode_return',
          'gait_params_first',
          'evaluations',
        )
      },
      indent=2,
    )
  )


if __name__ == '__main__':
  main()
