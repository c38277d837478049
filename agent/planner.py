"""Decision-time planning in the learned model (PlaNet's latent CEM, with the critic as terminal value).

From the filtered latent state, candidate plans (one action per agent step of the look-ahead) are
rolled out with the prior's mean; a plan scores its predicted rewards, discounted and weighted by the
predicted continuation, plus the critic's value of the last imagined state. The search starts from the
previous step's plan shifted by one step and is offered the actor's own imagined plan; the first
action of the best plan found is applied. A force-fed model (gait given) takes each planned action as the
forces its gait applies from the acting step's gait clock and phase on.
"""

import torch


class LatentPlanner:
  def __init__(
    self, wm, actor, critic, horizon=5, candidates=64, rounds=3, elites=8, init_std=0.3, gamma=0.95, gait=None
  ):
    self.wm, self.actor, self.critic, self.gait = wm, actor, critic, gait
    self.horizon, self.candidates, self.rounds, self.elites = horizon, candidates, rounds, elites
    self.init_std, self.gamma = init_std, gamma

  def _inputs(self, gait, n):
    """A step's model input from actions (n, A): the actions, or their forces from the clocks in gait."""
    if self.gait is None:
      return lambda a: a
    dev = self.gait.low.device
    at = lambda k: torch.as_tensor(gait[k], dtype=torch.float32, device=dev).reshape(1, 1).expand(n, 1)
    return self.gait.stepper(at('clock'), at('phase'))

  @torch.no_grad()
  def actor_plan(self, state, gait=None):
    """The actor's deterministic plan from a (1, .) state: (H, A)."""
    plan, inputs = [], self._inputs(gait, 1)
    for _ in range(self.horizon):
      a = self.actor.mode(self.wm.feat(state))
      plan.append(a[0])
      state, _ = self.wm.img_step(state, inputs(a), sample=False)
    return torch.stack(plan)

  @torch.no_grad()
  def score(self, state, plans, gait=None):
    """Predicted discounted return of (N, H, A) plans from a (1, .) state: (N,). gait: the acting step's
    gait clock and phase (a force-fed model's)."""
    n = plans.shape[0]
    s = {k: v.expand(n, -1) for k, v in state.items()}
    total = torch.zeros(n, device=plans.device)
    alive = torch.ones(n, device=plans.device)
    inputs = self._inputs(gait, n)
    for t in range(self.horizon):
      s, _ = self.wm.img_step(s, inputs(plans[:, t]), sample=False)
      f = self.wm.feat(s)
      total = total + alive * self.gamma**t * self.wm.dec_reward(f)[..., 0]
      alive = alive * torch.sigmoid(self.wm.dec_cont(f)[..., 0])
    return total + alive * self.gamma**self.horizon * self.critic(self.wm.feat(s))

  @torch.no_grad()
  def __call__(self, state, prev_plan=None, gait=None):
    """(action (1, A), plan (H, A)) for a (1, .) filtered state; prev_plan warm-starts the search; gait:
    the gait clock and phase now (a force-fed model's)."""
    if (self.gait is None) != (gait is None):
      raise ValueError('a force-fed planner needs the gait clock and phase, an action-fed one none')
    own = self.actor_plan(state, gait)
    mean = own if prev_plan is None else torch.cat([prev_plan[1:], prev_plan[-1:]])
    std = torch.full_like(mean, self.init_std)
    best, best_score = own, self.score(state, own[None], gait)[0]
    for r in range(self.rounds):
      plans = (mean[None] + std[None] * torch.randn((self.candidates,) + mean.shape, device=mean.device)).clamp(-1, 1)
      plans[0] = mean
      if r == 0:
        plans[1] = own
      scores = self.score(state, plans, gait)
      top = scores.topk(self.elites).indices
      if scores[top[0]] > best_score:
        best, best_score = plans[top[0]], scores[top[0]]
      elite = plans[top]
      mean, std = elite.mean(0), elite.std(0).clamp(min=0.05)
    return best[:1], best
