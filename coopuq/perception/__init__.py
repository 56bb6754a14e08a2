"""Perception: recorded or live scans and poses → the grids a robot forecasts from and is scored on.

Pure numpy (no torch, no Lightning, no dataset readers), so the simulator's users, the datasets
and the policy share one implementation:

- `config`: `WindowConfig`, the fusion and label modes;
- `neighbours`: who hears whom (also the simulator's `neighbors` observation);
- `grids`: a track's scans moved into one robot's frame and rasterised (`ogm.rasterize_scans`);
- `windows`: one window's inputs (`window_inputs`), whatever the fusion mode;
- `labels`: its future grids (`fused_scans`, `own_scans`, `oracle`);
- `online`: `OnlineWindows`, the same windows over live environment steps.

Import from the modules (`from coopuq.perception.online import OnlineWindows`): this package
imports none of them itself, so the simulator can use `neighbours` without the rest.
"""
