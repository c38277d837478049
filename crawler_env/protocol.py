"""The one evaluation protocol of every learner: the agent, the stable-baselines3 learners, random gaits.

During training, at the learner's evaluation cadence (in env steps), its current policy runs one
deterministic episode on each of the same `eval_episodes` selection seeds (SELECT_SEED on); an evaluation
whose median is within SELECT_MARGIN of the best so far runs on to `select_episodes` selection seeds and
competes on their median (the best of many 5-seed medians is mostly the luckiest). The best snapshot is
kept; the figure reported is its median over `final_episodes` held-out seeds (HELD_OUT_SEED on), which no
selection ever ran. Failures rank after every arrival (`stats.median_time`). Beside it, the robustness
figure: the same snapshot on the same held-out seeds from a randomised start with the training process noise
on (`AgentView(robust=True)`).
"""

import numpy as np

from crawler_env import stats
from crawler_env.agent_view import AgentView, flat_obs, note_milestones, run_episodes, time_ratio

SELECT_SEED = 10_000  # the first selection seed
HELD_OUT_SEED = 123  # the first held-out seed of a final evaluation
SELECT_MARGIN = 1.15
EVAL_EPISODES = 5
SELECT_EPISODES = 20
FINAL_EPISODES = 20


def seeds(first, n):
  return list(range(first, first + n))


def check_selection(eval_episodes, select_episodes):
  """One ValueError if select_episodes cannot run on from eval_episodes."""
  if select_episodes and select_episodes <= eval_episodes:
    raise ValueError(f'select_episodes must be 0 or more than eval_episodes ({eval_episodes}), got {select_episodes}')


def check_held_out(first, n, select_episodes):
  """One ValueError if a final evaluation's seeds would overlap the selection seeds."""
  used = set(seeds(SELECT_SEED, max(select_episodes, EVAL_EPISODES)))
  clash = sorted(used.intersection(seeds(first, n)))
  if clash:
    raise ValueError(f'final evaluation seeds {first}..{first + n - 1} overlap the selection seeds (e.g. {clash[0]})')


class Selection:
  """Chooses a learner's best snapshot from its evaluations during training.

  evaluate(seeds) runs the learner's current policy one deterministic episode per seed and returns the
  episode summaries (agent_view.summary). `best` is [median time or inf, -fraction arriving, -median speed
  where the median episode does not arrive (else 0), step] of the best evaluation so far (saved with a
  learner's checkpoint and given back on resume): among snapshots that do not arrive, the one that crawls
  furthest, not the first."""

  def __init__(self, evaluate, eval_episodes=EVAL_EPISODES, select_episodes=SELECT_EPISODES, best=None):
    check_selection(eval_episodes, select_episodes)
    self.evaluate, self.eval_episodes, self.select_episodes = evaluate, eval_episodes, select_episodes
    self.best = best

  def __call__(self, step):
    """One evaluation at `step`: (summaries on the eval seeds, their stats, the stats the selection rests
    on, whether this is the new best)."""
    ev = self.evaluate(seeds(SELECT_SEED, self.eval_episodes))
    st = stats.episode_stats(ev)
    key, sel = self.key(ev, st, step)
    if self.best is not None and len(self.best) == 3:  # a checkpoint's best from before the speed
      self.best = [self.best[0], self.best[1], 0.0, self.best[2]]
    better = key is not None and (self.best is None or key[:3] < self.best[:3])
    if better:
      self.best = key
    return ev, st, sel, better

  def key(self, ev, st, step):
    """The evaluation's key for the best snapshot and the statistics it rests on, or (None, st) when it is
    no candidate (its median beyond SELECT_MARGIN of the best's); a candidate runs on to select_episodes
    seeds, the first ones those already run."""
    n, ttg = self.select_episodes, st['time_to_goal_s']
    if n > len(ev) and ttg is not None:
      if self.best is not None and np.isfinite(self.best[0]) and ttg > SELECT_MARGIN * self.best[0]:
        return None, st
      ev = ev + self.evaluate(seeds(SELECT_SEED + len(ev), n - len(ev)))
      st = stats.episode_stats(ev)
      ttg = st['time_to_goal_s']
    slow = -(st['median_speed_mps'] or 0.0) if ttg is None else 0.0
    return [np.inf if ttg is None else ttg, -st['reached_goal_fraction'], slow, step], st


def note(progress, st, oracle_s=None, limit_s=None, **counters):
  """Appends an evaluation's statistics, at its counters (env_steps, wall_s, ...), to progress['evaluations']
  with its ratios, and notes the milestones it reached first."""
  med = st['time_to_goal_s']
  at = dict(counters, **st, oracle_ratio=time_ratio(med, oracle_s), limit_ratio=time_ratio(med, limit_s))
  progress.setdefault('evaluations', []).append(at)
  note_milestones(progress, at)
  return at


def final(evaluate, episodes=FINAL_EPISODES, first=HELD_OUT_SEED, select_episodes=SELECT_EPISODES):
  """The reported figure: the chosen snapshot's episodes on held-out seeds. Returns (seeds, summaries,
  stats)."""
  check_held_out(first, episodes, select_episodes)
  s = seeds(first, episodes)
  ev = evaluate(s)
  return s, ev, stats.episode_stats(ev)


def robustness(evaluate, seeds, limit_s=None):
  """The robustness figure of eval.json: evaluate (a robust evaluator) on the final evaluation's seeds."""
  st = stats.episode_stats(evaluate(seeds))
  return dict(
    robust_time_to_goal_s=st['time_to_goal_s'],
    robust_time_to_goal_p10_s=st['time_to_goal_p10_s'],
    robust_time_to_goal_p90_s=st['time_to_goal_p90_s'],
    robust_reached_goal_fraction=st['reached_goal_fraction'],
    robust_limit_ratio=time_ratio(st['time_to_goal_s'], limit_s),
  )


def lockstep_evaluator(world, act, oracle_s=None, limit_s=None, width=20, robust=False, per_batch=None):
  """evaluate(seeds) for any policy as run_episodes' act (a list of observations, None for an ended
  episode): `width` seeds stepped together, the views made once (robust: the robustness evaluation's);
  per_batch(seeds), if given, runs before each batch (e.g. to seed a policy's own draws)."""
  views = []

  def evaluate(seeds):
    seeds, out = list(seeds), []
    for i in range(0, len(seeds), width):
      chunk = seeds[i : i + width]
      while len(views) < len(chunk):
        views.append(AgentView(world, seed=chunk[len(views)], robust=robust))
      for view, s in zip(views, chunk):
        view.reseed(s)
      if per_batch is not None:
        per_batch(chunk)
      out += [ep.summary for ep in run_episodes(views[: len(chunk)], act, oracle_s=oracle_s, limit_s=limit_s)]
    return out

  return evaluate


def policy_evaluator(world, act_rows, oracle_s=None, limit_s=None, width=20, robust=False):
  """evaluate(seeds) for a feedforward policy: act_rows(flat observations [n, d], first) -> actions
  [n, act_dim] for the episodes still running (robust: the robustness evaluation's world)."""

  def act(obs, first):
    live = [i for i, o in enumerate(obs) if o is not None]
    out = [None] * len(obs)
    for i, a in zip(live, act_rows(np.stack([flat_obs(obs[i]) for i in live]), first)):
      out[i] = np.asarray(a, float)
    return out

  return lockstep_evaluator(world, act, oracle_s, limit_s, width, robust)
