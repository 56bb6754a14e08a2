"""The jobs `python -m coopuq.run job=NAME` runs (coopuq.jobs.registry), on the typed config
of coopuq.jobs.config."""
