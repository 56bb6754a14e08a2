"""Stage orchestration: cached, locked artifacts (datasets, predictor checkpoints)."""
