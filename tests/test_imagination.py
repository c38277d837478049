"""The imagination benchmark: its episodes' rewards are the world's, its forecast is open loop past the start."""

import numpy as np
import pytest
from benchmark_scripts import load

from crawler_env.agent_view import run_episode
from pipeline.evaluation import load_run

imagination = load('imagination')


@pytest.mark.xdist_group('smoke_run')  # one worker builds the shared run
def test_the_rewards_are_the_worlds_and_the_forecast_ignores_readings_after_its_start(smoke_run):
  _, view, agent, *_ = load_run(smoke_run, None, None, [], 'last', 0)
  gait = lambda obs, first: np.linspace(-0.8, 0.8, view.act_dim)
  steps, rewards = imagination.play(view, gait, 7, 12)
  view.reseed(7)
  ep = run_episode(view, gait, max_agent_steps=12)
  assert rewards.sum() == pytest.approx(ep.episode_return, rel=1e-9) and len(steps) == 13
  n = view.n_masses
  pred, travel = imagination.forecast(agent, steps, 3, 6, n)
  assert pred.shape == (6,) and np.all(np.isfinite(pred)) and np.isfinite(travel)
  late = [dict(s, obs=dict(s['obs'], imu=s['obs']['imu'] + 5.0)) if i > 3 else s for i, s in enumerate(steps)]
  again, travel_again = imagination.forecast(agent, late, 3, 6, n)
  np.testing.assert_array_equal(again, pred)  # open loop after step 3
  assert travel_again == travel
  early = [dict(s, obs=dict(s['obs'], imu=s['obs']['imu'] + 5.0)) if i == 2 else s for i, s in enumerate(steps)]
  assert not np.allclose(imagination.forecast(agent, early, 3, 6, n)[0], pred)  # filtered up to step 3
  # The measured travel: the last TOF reading of step 3 less that of step 9, averaged over the masses.
  tof = lambda i: np.asarray(steps[i]['obs']['tof']).reshape(-1, n)[-1].mean()
  assert imagination.true_travel(steps, 3, 6, n) == pytest.approx(tof(3) - tof(9))
