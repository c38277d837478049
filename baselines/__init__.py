"""Reference points for the learned gait: an oracle gait search and model-free baselines."""
