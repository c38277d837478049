from crawler_env.stats import median_time


def test_median_ranks_failures_last_and_averages_the_middle_pair():
  assert median_time([3.0, None, 1.0]) == 3.0
  assert median_time([None, None, 1.0]) is None
  assert median_time([4.0, 2.0, 1.0, 3.0]) == 2.5
  assert median_time([4.0, None, 1.0, 3.0]) == 3.5
  assert median_time([None, None, 1.0, 3.0]) is None
  assert median_time([]) is None


def test_episode_stats_hand_computed():
  from crawler_env.stats import episode_stats, median_index, percentile_time

  eps = [
    dict(time_to_goal_s=t, mean_speed_mps=v)
    for t, v in [(2.0, 0.25), (1.0, 0.5), (None, 0.01), (4.0, 0.125), (3.0, 0.2)]
  ]
  st = episode_stats(eps)
  assert st['time_to_goal_s'] == 3.0 and st['reached_goal_fraction'] == 0.8 and st['episodes'] == 5
  assert st['time_to_goal_p10_s'] == 1.0 and st['time_to_goal_p90_s'] is None  # the 90th lands on the failure
  assert st['median_speed_mps'] == 0.2 and st['p90_over_median'] is None
  assert percentile_time([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0], 0.9) == 9.0
  assert eps[median_index(eps)]['time_to_goal_s'] == 3.0
  st = episode_stats(eps[:2] + eps[3:])
  assert st['time_to_goal_s'] == 2.5 and st['time_to_goal_p90_s'] == 4.0 and st['p90_over_median'] == 1.6
