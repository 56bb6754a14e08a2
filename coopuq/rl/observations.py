"""What the policy sees each step (shared_rl.md): `ObservationConfig` and `PolicyObservations`.

    obs = PolicyObservations(ObservationConfig(obs="uncertainty"), env_config, num_envs=8,
                             fusion="early", predictor=frozen_predictor)
    obs.push(envs.reset()); o = obs.build()           # o["maps"] (E, R, 1 + h, 2, S, S) ...

`push` feeds a `StepBatch` (coopuq.rl.step_batch) into an `OnlineWindows` buffer over the E × R
robots; on `episode_start` the env's buffer is reset and its first step pushed `history + 1`
times (τ without delay): the robots stood still at their start. (With a delay d a window also
reads the neighbours' scans and windows up to 2d steps back, which the same rule fills, so the
first windows are full, whatever the delay.) The robots pushed as active are the `observed`
ones: in the world, or truncated this step (still in the world at their final step).

`build` makes every robot's window at once (`OnlineWindows.windows_batched`) and, with a
predictor, runs it once per step over every observed robot of every env in one batched
forward under `torch.no_grad()`, M samples (`coopuq.rl.forecasts`). Map frames per variant
(`ObservationConfig.obs`; T frames of C channels):

* perception (T = τ, C = 1): the past grids: own (fusion none), early-fused (early), or the
  element-wise max of the own grids and the neighbours' grids warped into the ego frame (late).
* prediction (T = 1 + h, C = 1): the current grid (the last perception frame), then the h
  fused forecasts.
* uncertainty: as prediction with C = 2 (occupancy, uncertainty; 0 for the current grid) by
  default, or C = 1 with `uncertainty_input="added"`, the authors' rule: the forecast plus the
  uncertainty where it is high. They add the entropy H in nats where H > 0.3; our maps are
  normalised by ln 2 (docs/conventions.md), so the threshold is 0.3 / ln 2 = 0.433 (the same
  cells) and the normalised u is added.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from coopuq import checks
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.warp import warp_to_ego
from coopuq.perception.config import WindowConfig
from coopuq.perception.online import OnlineWindows
from coopuq.rl.forecasts import MESSAGES, SharedForecasts, predict_fused
from coopuq.rl.runtime import RUNTIMES, backbone_runner
from coopuq.rl.step_batch import StepBatch
from coopuq.sim.lidar import beam_angles
from coopuq.sim.scenarios import EnvConfig

__all__ = ["ADDED_THRESHOLD", "OBSERVATIONS", "ObservationConfig", "PolicyObservations"]

OBSERVATIONS = ("perception", "prediction", "uncertainty")
UNCERTAINTY_INPUTS = ("channels", "added")
AUTHORS_ENTROPY_THRESHOLD = 0.3  # nats (authors_code_facts.md, "Policy and training")
ADDED_THRESHOLD = AUTHORS_ENTROPY_THRESHOLD / math.log(2.0)  # the same cells, normalised maps
PERCEPTION_FUSIONS = ("none", "early", "late")
_WINDOW_KEYS = ("past", "neighbor_past", "neighbor_pose", "neighbor_mask", "delay")


@dataclass(frozen=True)
class ObservationConfig:
    """The policy's observation variant (the rows of Table II).

    obs: perception | prediction | uncertainty (module docstring); uncertainty_input:
    channels (the paper: a second channel) | added (the authors' code: onto the forecast);
    samples: M VAE samples per forecast (demo 4; the authors used 8); delay: message delay in
    steps (0 in training; evaluation at 0 and 2 = 200 ms); messages: how an ego gets its
    neighbours' forecasts when forecasts are shared (`coopuq.rl.forecasts`): shared (each
    robot forecasts once and sends it) | recompute (the ego recomputes them from the
    neighbours' windows, as `CooperativePredictor.forward`; up to 1 + K times the work).
    """

    obs: str = "perception"
    uncertainty_input: str = "channels"
    samples: int = 4
    delay: int = 0
    messages: str = "shared"
    # how the predictor's backbone runs (coopuq.rl.runtime); like `threads`, not part of what
    # is trained: the same computation up to float rounding (compile draws its own normals)
    runtime: str = field(default="channels_last", metadata={"artifact": False})

    def __post_init__(self):
        checks.choice("policy.obs", self.obs, OBSERVATIONS)
        checks.choice("policy.runtime", self.runtime, RUNTIMES)
        checks.choice("policy.uncertainty_input", self.uncertainty_input, UNCERTAINTY_INPUTS)
        checks.integer("policy.samples", self.samples, minimum=1)
        checks.integer("policy.delay", self.delay, minimum=0)
        checks.choice("policy.messages", self.messages, MESSAGES)

    @property
    def needs_predictor(self) -> bool:
        return self.obs != "perception"

    def map_shape(self, past: int, future: int) -> tuple[int, int]:
        """(T, C) of the map frames."""
        if self.obs == "perception":
            return past, 1
        two = self.obs == "uncertainty" and self.uncertainty_input == "channels"
        return 1 + future, 2 if two else 1


def added_uncertainty(pred: torch.Tensor, unc: torch.Tensor) -> torch.Tensor:
    """The authors' single-channel map: forecast + u where u > 0.3 / ln 2 (module docstring)."""
    return pred + torch.where(unc > ADDED_THRESHOLD, unc, torch.zeros_like(unc))


def late_perception(windows: dict, resolution: float) -> torch.Tensor:
    """Eq. 5 on grids: each robot's own past grids (N, τ, S, S) and its present neighbours'
    (neighbor_past (N, K, τ, S, S), their frames neighbor_pose (N, K, 3), neighbor_mask
    (N, K)) warped into its frame, element-wise max → (N, τ, S, S). Grids are >= 0 and the
    warp is 0 where a neighbour's grid does not reach, so the max over the covered maps is the
    max with those zeros."""
    past = windows["past"]
    mask = windows["neighbor_mask"] > 0
    if not mask.any():
        return past
    owner = torch.nonzero(mask)[:, 0]
    warped, _ = warp_to_ego(
        windows["neighbor_past"][mask].unsqueeze(1),
        windows["neighbor_pose"][mask][:, None],
        resolution,
    )
    warped = warped[:, 0]
    return past.scatter_reduce(0, owner.view(-1, 1, 1, 1).expand_as(warped), warped, "amax")


class PolicyObservations:
    """The E × R robots' observations, step by step (module docstring).

    fusion: the cooperation mode of the windows (the predictor's own when one is given).
    predictor: a frozen `CooperativePredictor` (eval mode, on its device), required for
    prediction and uncertainty; with perception it adds `pred` / `unc` (e.g. for the cost).
    seed: the windows' generators (noise) and the predictor's samples: forward n runs with
    `torch.manual_seed(SeedSequence([seed, n]))` inside `torch.random.fork_rng`, so the
    samples depend on (seed, n) alone and the global torch generator (the policy's) is left
    as it was. `push` takes every world step; `build` is called at each decision (every
    `decision_interval` world steps, coopuq.rl.decisions), where the robots forecast and send
    their forecasts, so the message delay of shared forecasts counts decisions (delay / k).
    runtime: how the backbone runs (`coopuq.rl.runtime`: channels_last, eager or compile;
    the same computation up to float rounding); None: cfg.runtime (`policy.runtime`).
    """

    def __init__(
        self,
        cfg: ObservationConfig,
        env_config: EnvConfig,
        num_envs: int,
        fusion: str = "none",
        predictor: CooperativePredictor | None = None,
        seed: int = 0,
        runtime: str | None = None,
        decision_interval: int = 1,
    ):
        _check(cfg, fusion, predictor)
        if cfg.delay % decision_interval:
            raise ValueError(
                f"the message delay ({cfg.delay} world steps) must be a multiple of "
                f"rl.decision_interval ({decision_interval}): forecasts are sent once a decision"
            )
        self.cfg, self.env_config, self.fusion, self.predictor = cfg, env_config, fusion, predictor
        past, future = (predictor.cfg.past, predictor.cfg.future) if predictor else (5, 5)
        sharing = predictor is not None and predictor.shares_forecasts
        self.shared = (
            SharedForecasts(
                num_envs,
                env_config.num_robots,
                cfg.delay // decision_interval,
                env_config.comm_radius,
                env_config.max_neighbors,
            )
            if sharing and cfg.messages == "shared"
            else None
        )
        needs_windows = fusion in ("late", "middle") or (sharing and self.shared is None)
        self.window = WindowConfig(
            fusion=fusion,
            past=past,
            future=future,
            delay=cfg.delay,
            neighbor_windows=needs_windows if fusion != "none" else None,
            comm_radius=env_config.comm_radius,
            max_neighbors=env_config.max_neighbors,
        )
        self.buffer = OnlineWindows(
            self.window,
            num_envs,
            env_config.num_robots,
            beam_angles(env_config.num_beams),
            env_config.max_range,
            env_config.robot.radius,
            seed,
        )
        self.seed, self.forwards = int(seed), 0
        self.device = next(predictor.parameters()).device if predictor else torch.device("cpu")
        self.backbone = (
            None
            if predictor is None
            else backbone_runner(predictor.backbone, cfg.runtime if runtime is None else runtime)
        )
        self._last: StepBatch | None = None
        self._begins = np.zeros(num_envs, bool)  # episodes begun since the last build()
        # seconds spent so far, for benchmarks: windows and maps ("grids"), the forward
        self.timings = {"grids": 0.0, "predictor": 0.0}

    # -- feeding ---------------------------------------------------------------------------------
    def push(self, batch: StepBatch, envs: np.ndarray | None = None) -> None:
        """One world step of the vector env (after its reset or step); envs (E,) bool: only
        these envs moved in it (coopuq.rl.decisions holds the others), default all."""
        start = time.perf_counter()
        if batch.num_envs != self.buffer.num_envs or batch.num_robots != self.buffer.num_robots:
            raise ValueError(
                f"batch has {batch.num_envs} envs × {batch.num_robots} robots, expected "
                f"{self.buffer.num_envs} × {self.buffer.num_robots}"
            )
        moved = np.ones(batch.num_envs, bool) if envs is None else np.asarray(envs, bool)
        begins = batch.episode_start.any(axis=1) & moved
        starts = np.flatnonzero(begins)
        if len(starts):
            self.buffer.reset(starts)
            for _ in range(self.window.history):  # stood still before the first step
                self.buffer.push(
                    batch.scans[starts], batch.poses[starts], batch.observed[starts], starts
                )
        if moved.all():
            self.buffer.push(batch.scans, batch.poses, batch.observed)
        elif moved.any():
            idx = np.flatnonzero(moved)
            self.buffer.push(batch.scans[idx], batch.poses[idx], batch.observed[idx], idx)
        self._begins |= begins  # forecasts are sent once per decision, at build()
        self._last = batch
        self.timings["grids"] += time.perf_counter() - start

    # -- the observation ---------------------------------------------------------------------------
    def build(self, numpy: bool = False) -> dict:
        """maps (E, R, T, C, S, S), ego (E, R, 4) (goal x, y, velocity forward, left; robot
        frame), neighbors (E, R, K, 8), neighbor_mask (E, R, K), and with a predictor pred, unc
        (E, R, h, S, S); float32 CPU torch tensors (the predictor runs on its own device), or
        numpy with numpy=True. Rows of robots not observed are zero."""
        batch = self._last
        if batch is None:
            raise RuntimeError("push a StepBatch before build()")
        start = time.perf_counter()
        if self.shared is not None:  # the robots send their forecasts once per decision
            self.shared.update(self._begins, batch.poses, batch.observed)
        self._begins[:] = False
        windows = self.buffer.windows_batched()
        ready = windows["ready"]
        e_n, r_n = ready.shape
        h, s = self.window.future, self.window.size
        # every row, ready or not (rows not ready are zero windows and give zero maps)
        rows = {
            key: torch.from_numpy(v.reshape(e_n * r_n, *v.shape[2:])).to(self.device)
            for key, v in windows.items()
            if key in _WINDOW_KEYS
        }
        if self.fusion == "late":
            current = late_perception(rows, self.window.resolution)
        else:
            current = rows["past"]
        pred = unc = None
        if self.predictor is not None:
            forward = time.perf_counter()
            pred, unc = self._forecast(rows, ready, windows["neighbor_mask"])
            start += time.perf_counter() - forward  # counted as the predictor's
            self.timings["predictor"] += time.perf_counter() - forward
        out = {"maps": self._maps(current, pred, unc).reshape(e_n, r_n, -1, *self._map_dims())}
        if pred is not None:
            out["pred"], out["unc"] = (
                pred.reshape(e_n, r_n, h, s, s),
                unc.reshape(e_n, r_n, h, s, s),
            )
        ego = np.concatenate([batch.goal, batch.velocity], axis=-1)
        for key, value in (
            ("ego", ego),
            ("neighbors", batch.neighbors),
            ("neighbor_mask", batch.neighbor_mask),
        ):
            out[key] = torch.from_numpy(np.ascontiguousarray(value, np.float32)).to(self.device)
        if numpy:
            out = {key: value.cpu().numpy() for key, value in out.items()}
        elif self.device.type != "cpu":  # the policy's networks run on the CPU (rl.accelerator)
            out = {key: value.cpu() for key, value in out.items()}
        self.timings["grids"] += time.perf_counter() - start
        return out

    def _map_dims(self) -> tuple[int, int, int]:
        _, c_len = self.cfg.map_shape(self.window.past, self.window.future)
        return c_len, self.window.size, self.window.size

    def _maps(self, current, pred, unc) -> torch.Tensor:
        """(N, T, C, S, S) map frames of the variant from the current grids (N, τ, S, S) and
        the forecasts (N, h, S, S)."""
        if self.cfg.obs == "perception":
            return current.unsqueeze(2)
        now = current[:, -1:]
        if self.cfg.obs == "prediction":
            return torch.cat([now, pred], 1).unsqueeze(2)
        if self.cfg.uncertainty_input == "added":
            return torch.cat([now, added_uncertainty(pred, unc)], 1).unsqueeze(2)
        occupancy = torch.cat([now, pred], 1)
        return torch.stack([occupancy, torch.cat([torch.zeros_like(now), unc], 1)], 2)

    def _forecast(self, rows: dict, ready: np.ndarray, neighbor_mask: np.ndarray):
        """Fused forecast and uncertainty (E·R, h, S, S), zero for robots not ready."""
        seed = int(np.random.SeedSequence([self.seed, self.forwards]).generate_state(1)[0])
        self.forwards += 1
        flat = torch.from_numpy(np.flatnonzero(ready)).to(self.device)
        if len(flat) == 0:  # every robot has left (each env resets on its next step)
            h, s = self.window.future, self.window.size
            zeros = torch.zeros((ready.size, h, s, s), device=self.device)
            return zeros, zeros.clone()
        every = len(flat) == ready.size
        picked = rows if every else {key: v.index_select(0, flat) for key, v in rows.items()}
        devices = [self.device.index or 0] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices), torch.no_grad():
            torch.manual_seed(seed)
            if self.shared is not None:
                pred, unc = self.shared.predict(
                    self.predictor, picked, ready, neighbor_mask, self.cfg.samples, self.backbone
                )
            else:
                pred, unc = predict_fused(self.predictor, picked, self.cfg.samples, self.backbone)
        unc = unc.clamp(0.0, 1.0)  # eq. 11's 1 / Σw reaches 1 + ε where one map is u = 1
        if every:
            return pred, unc
        shape = (ready.size, *pred.shape[1:])
        return (
            pred.new_zeros(shape).index_copy_(0, flat, pred),
            unc.new_zeros(shape).index_copy_(0, flat, unc),
        )


def _check(cfg, fusion: str, predictor) -> None:
    if not isinstance(cfg, ObservationConfig):
        raise ValueError(f"cfg must be an ObservationConfig, got {type(cfg).__name__}")
    if predictor is None:
        if cfg.needs_predictor:
            raise ValueError(f"policy.obs={cfg.obs!r} needs a predictor (got none)")
        if fusion not in PERCEPTION_FUSIONS:
            raise ValueError(f"perception takes fusion in {PERCEPTION_FUSIONS}, got {fusion!r}")
        return
    if not isinstance(predictor, CooperativePredictor):
        raise ValueError(
            f"predictor must be a CooperativePredictor, got {type(predictor).__name__}"
        )
    if predictor.training:
        raise ValueError("the predictor must be frozen in eval mode (call .eval())")
    if predictor.fusion != fusion:
        raise ValueError(f"fusion={fusion!r} but the predictor was built for {predictor.fusion!r}")
