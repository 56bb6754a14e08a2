"""The jobs that `python -m coopuq.run` can run; each takes typed config objects only."""
