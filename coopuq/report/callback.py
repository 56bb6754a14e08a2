"""A Hydra callback: when a multirun ends, write Table I (and the Fig. 4 panel) into its dir."""

from __future__ import annotations

from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig


class Table1Callback(Callback):
    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        from coopuq.report.table1 import write_table1

        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            paths = write_table1(sweep_dir)
        except (ValueError, OSError) as err:
            print(f"table    skipped: {err}")
            return
        if not paths:
            return
        for p in paths:
            print(f"table    {p}")
        print((sweep_dir / "table1.md").read_text())
        try:
            from coopuq.report.figures import fig4_from_sweep

            fig = fig4_from_sweep(sweep_dir)
            if fig is not None:
                print(f"figure   {fig}")
        except (ValueError, OSError) as err:  # a refused checkpoint is a CheckpointError
            print(f"figure   skipped: {err}")
