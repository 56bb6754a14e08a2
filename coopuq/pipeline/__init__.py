"""Stage orchestration: artifact recipes (what defines a dataset or a predictor checkpoint,
its cache key, how to build it) and the cached, locked store they are built into."""
