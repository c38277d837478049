from pipeline.stats import median_time


def test_median_ranks_failures_last_and_averages_the_middle_pair():
  assert median_time([3.0, None, 1.0]) == 3.0
  assert median_time([None, None, 1.0]) is None
  assert median_time([4.0, 2.0, 1.0, 3.0]) == 2.5
  assert median_time([4.0, None, 1.0, 3.0]) == 3.5
  assert median_time([None, None, 1.0, 3.0]) is None
  assert median_time([]) is None
