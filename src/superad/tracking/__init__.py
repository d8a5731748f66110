"""MLflow plumbing: the run of a training, its params, tags, tables and pictures."""
