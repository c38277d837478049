"""The wiring between the world (`crawler_env`) and the learner (`agent`). config: the run config (world,
learner, run) and its presets; references: the yardsticks (speed oracle, schedule limit) a run is measured
against, asked for before training; episodes: the agent in the world (its act function, weights, seeded
episodes); trainer: the training loop and its checkpoints; evaluation: evaluate_run (eval.json, figures,
video); profiling: where the wall-clock goes. `train.py` and `evaluate.py` are its doors.
"""
