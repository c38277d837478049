"""The schedule limit: the fastest a body reaches the goal through the agent's own interface.

  python -m baselines.limit [--xml FILE] [--out FILE] [--candidates 96] [--rounds 4] [--lookahead 0.3]
                           [--restarts 3] [--polish-evals 3000] [--receding]
Receding-horizon search on the true simulator from the true state (clean sensors, no process noise):
at every agent step (action_repeat control steps) a cross-entropy search over plans of the look-ahead
(one gait of the body's gait box per agent step) picks the gait to apply for that step; the gait's
phase runs on as in the world. Candidates are ranked by arrival within the look-ahead (earlier better),
then by the distance travelled. The search starts from the previous step's plan shifted by one step (a
warm start) and tries the speed oracle's gait held throughout; a schedule slower than the oracle's fixed
gait is replaced by that gait held throughout (a fixed gait is a schedule too), so the limit is never
slower than the oracle. Evaluation has no process noise, so the schedule replayed open loop through
`AgentView` from a reset gives the same time to the control step.

The limit a run is measured against (`reference`, cached) is `strong`: the best of several stated
searches (the receding search from several seeds at twice the budget, once with a terminal value, the
repeat-10 schedule at repeat 1 with the absolute phase, then a whole-schedule CMA-ES polish of the best),
and then any learner's schedule kept for the body (`learn`, benchmarks/learned.py) that arrives earlier;
`--receding` runs the one receding-horizon search alone (uncached). Prints the time to goal and each
search's, and writes the schedule (actions in [-1, 1]^d, one per agent step) as JSON.
"""

import argparse
import json
import math
import os
import time

import numpy as np

import crawler_env
import rundir
from baselines import cache, oracle
from crawler_env import crawler, gait, rollout
from crawler_env.agent_view import ACTION_REPEAT, TRAIN_TIME_LIMIT, AgentView, WorldConfig, run_episode

CANDIDATES, ROUNDS, ELITES, LOOKAHEAD_S = 96, 4, 8, 0.3
POLISH_EVALS = 3000
RESTARTS = 3  # the strong limit's receding searches (seeds)
LEARNED = 'learned'  # the cache kind of learners' schedules, folded into the limit


class Sim:
  """The true physics under a gait oscillator, saved and restored as one state."""

  def __init__(self, physics, gait_phase='continuous', goal=crawler.GOAL_DISTANCE):
    self.physics, self.goal = physics, goal
    self.low, self.high = physics.body.gait_bounds()
    with physics.reset_context():
      pass
    self.start = physics.center_of_mass().item(0)
    self.osc = gait.Gait(crawler.CONTROL_TIMESTEP, mode=gait_phase, n_act=physics.body.n_act)
    self.steps = 0
    self.initial = self.save()

  def save(self):
    return self.physics.integration_state(), self.osc.state_dict(), self.steps

  def restore(self, state):
    s, osc, steps = state
    self.physics.set_integration_state(s)
    self.osc.load_state_dict(osc)
    self.steps = steps

  def distance(self):
    return self.physics.center_of_mass().item(0) - self.start

  def run(self, action, n):
    """Holds the gait of a unit action for up to n control steps; returns (arrived, steps taken)."""
    # Clipped again as the task clips its actions, so a replay through AgentView is exact.
    p = np.clip(gait.from_unit(np.asarray(action, float), self.low, self.high), self.low, self.high).tolist()
    arrived, k = rollout.hold(self.physics, self.osc, p, n, self.start, self.goal)
    self.steps += k
    return arrived, k


def search(
  xml=None,
  action_repeat=ACTION_REPEAT,
  gait_phase='continuous',
  candidates=CANDIDATES,
  rounds=ROUNDS,
  lookahead=LOOKAHEAD_S,
  time_limit=TRAIN_TIME_LIMIT,
  seed=0,
  oracle_evals=600,
  numerics=None,
  terminal=False,
):
  """The receding-horizon schedule; returns a JSON-able dict (time_to_goal_s None where no schedule
  found arrives within time_limit, with the distance travelled). terminal: plans that do not arrive are
  ranked by the distance plus the centre of mass's speed times the look-ahead (a value past its end)."""
  t0 = time.time()
  physics = rollout.physics_for(xml, **(numerics or {}))
  sim = Sim(physics, gait_phase)
  dim = len(sim.low)
  ref = oracle.reference(xml, oracle_evals, numerics=numerics) if oracle_evals else None
  ref_action = gait.to_unit(ref['gait_params_first'], sim.low, sim.high) if ref else np.zeros(dim)
  horizon = max(int(round(lookahead / crawler.CONTROL_TIMESTEP)), action_repeat)
  rng = np.random.default_rng(seed)
  max_steps = int(round(time_limit / crawler.CONTROL_TIMESTEP))
  seg = action_repeat  # a plan is one gait per agent step of the look-ahead
  segments = int(math.ceil(horizon / seg))
  plan = np.tile(ref_action, (segments, 1))
  schedule, arrived, sims = [], False, 0
  while not arrived and sim.steps < max_steps:
    here = sim.save()
    mean, std = plan.copy(), np.full(plan.shape, 0.5)
    best = None
    for r in range(rounds):
      xs = np.clip(rng.normal(mean, std, size=(candidates,) + plan.shape), -1, 1)
      xs[0] = mean
      if r == 0:
        xs[1] = ref_action
      scored = []
      for x in xs:
        sim.restore(here)
        ok, n = False, 0
        for g in x:
          ok, k = sim.run(g, min(seg, horizon - n))
          n += k
          if ok or n >= horizon:
            break
        sims += n
        # Earlier arrival first, then farther travel.
        value = sim.distance() + (sim.physics.center_of_mass().item(1) * lookahead if terminal else 0.0)
        scored.append(((0, n) if ok else (1, -value), x))
      scored.sort(key=lambda s: s[0])
      if best is None or scored[0][0] < best[0]:
        best = scored[0]
      elite = np.array([x for _, x in scored[:ELITES]])
      mean, std = elite.mean(0), np.maximum(elite.std(0), 0.05)
    sim.restore(here)
    plan = best[1]
    arrived, _ = sim.run(plan[0], action_repeat)
    schedule.append(plan[0].tolist())
    plan = np.concatenate([plan[1:], plan[-1:]])  # warm start: the rest of the plan
  t_goal = sim.steps * crawler.CONTROL_TIMESTEP if arrived else None
  out = dict(
    method='limit',
    xml=xml or 'default',
    time_to_goal_s=round(t_goal, 6) if arrived else None,
    distance_m=sim.distance(),
    schedule=schedule,
    source='search',
    action_repeat=action_repeat,
    gait_phase=gait_phase,
    candidates=candidates,
    rounds=rounds,
    lookahead_s=lookahead,
    control_steps_simulated=sims,
    search_wall_s=time.time() - t0,
    oracle_time_to_goal_s=ref['time_to_goal_s'] if ref else None,
  )
  o = ref['time_to_goal_s'] if ref else None
  if o is not None and (t_goal is None or t_goal > o):
    # A fixed gait is a schedule: the oracle's, held for every agent step.
    n = int(math.ceil(round(o / crawler.CONTROL_TIMESTEP) / action_repeat))
    out.update(time_to_goal_s=o, schedule=[ref_action.tolist()] * n, source='oracle', distance_m=sim.goal)
  return out


def play(sim, schedule, action_repeat, max_steps=None):
  """Replays a schedule (unit actions, one per agent step) from the start in sim; (arrived, control steps,
  distance). Past max_steps (default: the schedule's own length) it stops."""
  sim.restore(sim.initial)
  arrived, n = False, 0
  max_steps = max_steps or len(schedule) * action_repeat
  for a in schedule:
    arrived, k = sim.run(a, min(action_repeat, max_steps - n))
    n += k
    if arrived or n >= max_steps:
      break
  return arrived, n, sim.distance()


def polish(result, xml=None, evals=POLISH_EVALS, sigma0=0.1, seed=0, numerics=None, time_limit=TRAIN_TIME_LIMIT):
  """A whole-schedule search: CMA-ES over every action of the result's open-loop schedule at once, started
  from it. Its objective is the distance covered by the schedule's own arrival step, a smooth proxy for the
  time to goal (a schedule that covers more by then arrives no later); each improvement that arrives
  earlier shortens the schedule and the search goes on from there. Returns a copy of result with the
  polished schedule (unchanged where nothing arrives earlier)."""
  import cma

  if result['time_to_goal_s'] is None:
    return dict(result)
  k, phase = result['action_repeat'], result['gait_phase']
  physics = rollout.physics_for(xml, **(numerics or {}))
  sim = Sim(physics, phase)
  best = np.array(result['schedule'], float)
  ok, steps, _ = play(sim, best, k)
  assert ok, 'the schedule to polish must arrive'
  used, out = 0, dict(result)
  while used < evals:
    n_act = int(math.ceil(steps / k))
    x0 = best[:n_act].ravel()
    es = cma.CMAEvolutionStrategy(
      x0, sigma0, dict(bounds=[-1, 1], seed=seed + used + 1, verbose=-9, maxfevals=evals - used, tolfun=1e-6)
    )
    improved = False
    while not es.stop() and not improved:
      xs = es.ask()
      # Distance by step `steps`, never stopping at the goal: more means an arrival no later.
      sim.goal = math.inf
      fs = [-play(sim, np.reshape(x, (n_act, -1)), k, steps)[2] for x in xs]
      sim.goal = result.get('goal_m', crawler.GOAL_DISTANCE)
      used += len(xs)
      es.tell(xs, fs)
      cand = np.reshape(es.result.xbest, (n_act, -1))
      ok, n, _ = play(sim, cand, k)
      if ok and n < steps:
        best, steps, improved = cand, n, True
    if not improved:
      break
  if steps < round(result['time_to_goal_s'] / crawler.CONTROL_TIMESTEP):
    out.update(time_to_goal_s=round(steps * crawler.CONTROL_TIMESTEP, 6), schedule=best.tolist(), source='polish')
  out['polish_evals'] = used
  return out


def strong(
  xml=None,
  action_repeat=ACTION_REPEAT,
  gait_phase='continuous',
  restarts=RESTARTS,
  polish_evals=POLISH_EVALS,
  oracle_evals=600,
  numerics=None,
  time_limit=TRAIN_TIME_LIMIT,
  **opts,
):
  """The best of several stated searches: the receding-horizon search from `restarts` seeds at twice the
  budget, once with a terminal value (the centre of mass's speed carried past the look-ahead), the
  repeat-10 absolute-phase limit's schedule replayed where the interface is repeat 1 with the absolute phase, then
  the whole-schedule polish of the best. Returns the best result with `searches`: each one's time."""
  t0, found = time.time(), []
  kw = dict(_options(opts), numerics=numerics, oracle_evals=oracle_evals, time_limit=time_limit)
  kw.update(candidates=2 * kw['candidates'])
  for s in range(restarts):
    found.append((f'receding seed {s}', search(xml, action_repeat, gait_phase, **dict(kw, seed=s))))
  found.append(('receding, terminal value', search(xml, action_repeat, gait_phase, **dict(kw, terminal=True))))
  if action_repeat == 1 and gait_phase == 'absolute':
    # The repeat-10 limit itself (polished, cached), so this limit is never above it.
    r10 = reference(xml, ACTION_REPEAT, gait_phase, oracle_evals, restarts, polish_evals, numerics=numerics, **opts)
    if r10['time_to_goal_s'] is not None:
      rep = dict(r10, action_repeat=1, schedule=[a for a in r10['schedule'] for _ in range(ACTION_REPEAT)])
      found.append(('repeat-10 schedule replayed', dict(rep, source='repeat-10')))
  rank = lambda r: math.inf if r['time_to_goal_s'] is None else r['time_to_goal_s']
  best = min((r for _, r in found), key=rank)
  polished = polish(best, xml, polish_evals, numerics=numerics)
  found.append(('whole-schedule polish of the best', polished))
  out = dict(min((r for _, r in found), key=rank))
  out.update(
    searches=[dict(name=n, time_to_goal_s=r['time_to_goal_s'], source=r.get('source')) for n, r in found],
    strong_wall_s=time.time() - t0,
  )
  return out


def _options(kwargs):
  return dict(dict(candidates=CANDIDATES, rounds=ROUNDS, lookahead=LOOKAHEAD_S, seed=0), **kwargs)


def reference_key(
  xml=None,
  action_repeat=ACTION_REPEAT,
  gait_phase='continuous',
  oracle_evals=600,
  restarts=RESTARTS,
  polish_evals=POLISH_EVALS,
  **kwargs,
):
  """The cache key of reference(): the compiled model, the interface, the searches and their code."""
  physics = rollout.physics_for(xml, **(kwargs.get('numerics') or {}))
  opts = _options(kwargs)
  return (
    f'{cache.model_hash(physics)}-k{action_repeat}-{gait_phase}-c{opts["candidates"]}-r{opts["rounds"]}'
    f'-h{opts["lookahead"]}-s{opts["seed"]}-o{oracle_evals}-x{restarts}-p{polish_evals}-v{search_code()}'
  )


def search_code():
  """The version of the limit's search code (cache.code_version, the oracle's included), in its cache key."""
  return cache.code_version(search, polish, play, strong, Sim, *cache.physics_code()) + oracle.search_code()[:4]


def reference(
  xml=None,
  action_repeat=ACTION_REPEAT,
  gait_phase='continuous',
  oracle_evals=600,
  restarts=RESTARTS,
  polish_evals=POLISH_EVALS,
  compute=True,
  **kwargs,
):
  """The limit's dict for a body and interface (`strong` at the given budgets), cached on disk by the
  compiled model and the searches, with the learners' kept schedules folded in (`fold_learned`);
  compute=False: None where nothing is cached (no search)."""
  key = reference_key(xml, action_repeat, gait_phase, oracle_evals, restarts, polish_evals, **kwargs)
  opts = dict(_options(kwargs), oracle_evals=oracle_evals, restarts=restarts, polish_evals=polish_evals)
  if not compute:
    out = cache.lookup('limit', key)
  else:
    out = cache.cached('limit', key, lambda: strong(xml, action_repeat, gait_phase, **opts))
  return out and fold_learned(out, xml, action_repeat, gait_phase, kwargs.get('numerics'))


def learned_key(xml, action_repeat, gait_phase, numerics=None, physics=None):
  """The prefix of the kept learners' schedules of a body and interface: the compiled model, the interface."""
  physics = physics or rollout.physics_for(xml, **(numerics or {}))
  return f'{cache.model_hash(physics)}-k{action_repeat}-{gait_phase}'


def learn(xml, action_repeat, gait_phase, schedule, name, shipped=False, numerics=None, goal=crawler.GOAL_DISTANCE):
  """Keeps a learner's open-loop schedule of a body and interface (benchmarks/learned.py), replayed here to its
  time; reference() folds it into the limit from then on. Returns the time (None: it never arrives, not kept)."""
  if abs(goal - crawler.GOAL_DISTANCE) > 1e-12:
    return None  # the limit is made for the references' goal
  physics = rollout.physics_for(xml, **(numerics or {}))
  key = learned_key(xml, action_repeat, gait_phase, physics=physics)
  ok, steps, dist = play(Sim(physics, gait_phase, goal), np.asarray(schedule, float), action_repeat)
  if not ok:
    return None
  t = round(steps * crawler.CONTROL_TIMESTEP, 6)
  entry = dict(name=name, time_to_goal_s=t, distance_m=dist, schedule=np.asarray(schedule, float).tolist())
  cache.keep(LEARNED, f'{key}--{name}', entry, shipped)
  return t


def fold_learned(result, xml, action_repeat, gait_phase, numerics=None):
  """result, or where a kept learner's schedule arrives earlier (each replayed here from rest, so an entry
  of other physics code counts at its time today) that schedule, with the search named in `searches`."""
  physics = rollout.physics_for(xml, **(numerics or {}))
  kept = cache.entries(LEARNED, learned_key(xml, action_repeat, gait_phase, physics=physics) + '--')
  if not kept:
    return result
  sim, best = Sim(physics, gait_phase), None
  for entry in kept.values():
    schedule = np.asarray(entry['schedule'], float)
    ok, steps, dist = play(sim, schedule, action_repeat)
    if ok and (best is None or steps < best[0]):
      best = steps, dist, schedule, entry['name']
  out = dict(result)
  t = None if best is None else round(best[0] * crawler.CONTROL_TIMESTEP, 6)
  out['searches'] = [*result.get('searches', []), dict(name=f"learners' schedules ({len(kept)})", time_to_goal_s=t)]
  if t is not None and (result['time_to_goal_s'] is None or t < result['time_to_goal_s']):
    n = int(math.ceil(best[0] / action_repeat))
    out.update(time_to_goal_s=t, distance_m=best[1], schedule=best[2][:n].tolist(), source='learner', learner=best[3])
  return out


def replay(result, world=None):
  """The schedule replayed open loop through AgentView from a reset (clean sensors): an `Episode`, its
  summary against the speed oracle and the limit itself."""
  view = AgentView(
    world
    or WorldConfig(
      action_repeat=result['action_repeat'],
      gait_phase=result['gait_phase'],
      xml='' if result['xml'] == 'default' else result['xml'],
    ),
    seed=0,
    sensor_noise=False,
  )
  schedule = [np.asarray(a, float) for a in result['schedule']]
  steps = iter(schedule)
  return run_episode(
    view,
    lambda obs, first: next(steps),
    max_agent_steps=len(schedule),
    oracle_s=result['oracle_time_to_goal_s'],
    limit_s=result['time_to_goal_s'],
  )


def episode(result):
  """eval.json of the limit: the replayed schedule's summary against itself and the speed oracle."""
  s = replay(result).summary
  return dict(
    s,
    method='limit',
    xml=result['xml'],
    source=result['source'],
    distance_m=result['distance_m'],
    schedule=result['schedule'],
  )


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--xml', help='crawler MJCF (default: the shipped body)')
  p.add_argument('--action-repeat', type=int, default=ACTION_REPEAT)
  p.add_argument('--gait-phase', choices=gait.PHASES, default='continuous')
  p.add_argument('--candidates', type=int, default=CANDIDATES)
  p.add_argument('--rounds', type=int, default=ROUNDS)
  p.add_argument('--lookahead', type=float, default=LOOKAHEAD_S, help='s')
  p.add_argument('--oracle-evals', type=int, default=600)
  p.add_argument('--out', help='schedule JSON (default: runs/limit/BODY.json)')
  p.add_argument('--logdir', help='also write eval.json (the fields of every method) here')
  p.add_argument('--restarts', type=int, default=RESTARTS, help="the receding searches' seeds")
  p.add_argument('--polish-evals', type=int, default=POLISH_EVALS, help='whole-schedule CMA-ES evaluations')
  p.add_argument('--receding', action='store_true', help='the one receding-horizon search alone (uncached)')
  a = p.parse_args(argv)
  opts = dict(candidates=a.candidates, rounds=a.rounds, lookahead=a.lookahead)
  try:
    if a.receding:
      out = search(a.xml, a.action_repeat, a.gait_phase, oracle_evals=a.oracle_evals, **opts)
    else:
      out = reference(a.xml, a.action_repeat, a.gait_phase, a.oracle_evals, a.restarts, a.polish_evals, **opts)
      for s in out['searches']:
        print(f'  {s["name"]}: {s["time_to_goal_s"]} s')
  except crawler_env.CrawlerModelError as e:
    raise SystemExit(f'error: {e}') from None
  body = os.path.basename(a.xml or crawler_env.DEFAULT_XML)[:-4]
  path = a.out or os.path.join('runs', 'limit', body + '.json')
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  with open(path, 'w') as f:
    json.dump(out, f, indent=1)
  if a.logdir:
    rundir.write_json(a.logdir, rundir.EVAL, episode(out))
  t = out['time_to_goal_s']
  print(
    f'{body}: schedule limit {"none" if t is None else f"{t:.2f} s"} '
    f'({"distance " + format(out["distance_m"], ".3f") + " m, " if t is None else ""}'
    f'{len(out["schedule"])} agent steps, from {out["source"]}; speed oracle {out["oracle_time_to_goal_s"]} s); '
    f'schedule in {path}'
  )


if __name__ == '__main__':
  main()
