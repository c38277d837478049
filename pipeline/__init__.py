"""The wiring between the world (`crawler_env`) and the learner (`agent`).

config: the run config (world, learner, run) and its presets; episodes: the agent in the world
(run_episode, weights); trainer: the training loop and its checkpoints; evaluation: evaluate_run
(eval.json, figures, video); references: the yardsticks (speed oracle); stats: how episodes and seeds are summarised. `train.py` and `evaluate.py` are its doors.
"""
