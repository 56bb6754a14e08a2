"""What a prediction window is made of: `WindowConfig`, the fusion and label modes.

One config for both paths that build windows (docs/conventions.md, "Prediction windows"): the
recorded one (`coopuq.data.windows.WindowDataset`) and the live one
(`coopuq.perception.online.OnlineWindows`), so the communication radius, the K nearest
neighbours, the delay and the localisation noise are chosen in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from coopuq import checks, limits

FUSION_MODES = ("none", "early", "late", "middle")

FUSED_SCANS = "fused_scans"  # the future scans of every active robot (the team's view)
OWN_SCANS = "own_scans"  # the ego robot's own future scans (SOGMP's convention)
ORACLE = "oracle"  # the true occupancy of the recorded world (simulated data only)
LABEL_MODES = (FUSED_SCANS, OWN_SCANS, ORACLE)
_RENAMED = {"world": ORACLE, "scans": OWN_SCANS}  # the label names before issue 9


def _check_label(name: str, value) -> str:
    if value in _RENAMED:
        raise ValueError(
            f"{name}={value!r} was renamed: use {_RENAMED[value]!r} "
            f"(labels are {', '.join(LABEL_MODES)})"
        )
    return checks.choice(name, value, LABEL_MODES)


@dataclass(frozen=True)
class WindowConfig:
    """One window: robot i at time t, τ past input grids and h future label grids.

    labels: what `future` holds (`LABEL_MODES`): `fused_scans` (default, the paper's labels),
    `own_scans`, or `oracle` (true occupancy; simulated data only). extra_labels: further
    label modes, each added to an item as `future_<mode>` (e.g. `future_oracle`), so one pass
    scores a forecast on two label sets.
    """

    fusion: str = "none"
    past: int = 5  # τ
    future: int = 5  # h
    delay: int = 0  # steps of neighbour staleness (2 = 200 ms)
    max_delay: int | None = None  # > delay: a delay drawn per window in [delay, max_delay]
    neighbor_windows: bool | None = None  # neighbours' own windows (default: late, middle)
    pose_noise: float = 0.0  # m, std of the noise on shared positions
    heading_noise: float = 0.0  # rad, std of the noise on shared headings
    comm_radius: float = 7.0  # m; inf: everyone hears everyone
    max_neighbors: int = 2  # K
    size: int = 64
    resolution: float = 0.1
    labels: str = FUSED_SCANS
    extra_labels: tuple[str, ...] = ()
    # per DataLoader worker (WindowDataset only); does not change a trained model
    cache_episodes: int = field(default=64, metadata={"artifact": False})

    def __post_init__(self):
        if self.fusion not in FUSION_MODES:
            raise ValueError(f"fusion must be one of {FUSION_MODES}, got {self.fusion!r}")
        checks.integer("past", self.past, minimum=1, maximum=limits.FRAMES)
        checks.integer("future", self.future, minimum=1, maximum=limits.FRAMES)
        checks.integer("delay", self.delay, minimum=0, maximum=limits.FRAMES)
        if self.max_delay is not None:
            checks.integer("max_delay", self.max_delay, minimum=0, maximum=limits.FRAMES)
            if self.max_delay < self.delay:
                raise ValueError(f"max_delay {self.max_delay} < delay {self.delay}")
        if self.neighbor_windows is not None:
            checks.flag("neighbor_windows", self.neighbor_windows)
        checks.number("pose_noise", self.pose_noise, maximum=limits.LENGTH)
        checks.number("heading_noise", self.heading_noise)
        comm = checks.real_number(self.comm_radius)
        if comm is None or not comm >= 0:  # NaN fails too
            raise ValueError(f"comm_radius must be a number >= 0, got {self.comm_radius!r}")
        checks.integer("max_neighbors", self.max_neighbors, minimum=0, maximum=limits.ROBOTS)
        checks.integer("size", self.size, minimum=2, maximum=limits.GRID)
        if self.size % 2:
            raise ValueError(f"size must be even, got {self.size}")
        checks.number("resolution", self.resolution, strict=True, maximum=limits.LENGTH)
        checks.integer("cache_episodes", self.cache_episodes, 1, limits.CACHED_EPISODES)
        _check_label("labels", self.labels)
        extra = self.extra_labels
        if isinstance(extra, str) or not isinstance(extra, (tuple, list)):
            raise ValueError(f"extra_labels must be a list of label modes, got {extra!r}")
        for mode in extra:
            _check_label("extra_labels", mode)
        if len(set(extra)) != len(extra):
            raise ValueError(f"extra_labels must not repeat a mode, got {list(extra)}")
        object.__setattr__(self, "extra_labels", tuple(extra))  # a list from YAML, frozen

    @property
    def with_neighbor_windows(self) -> bool:
        if self.neighbor_windows is None:
            return self.fusion in ("late", "middle")
        return self.neighbor_windows and self.fusion != "none"

    @property
    def label_modes(self) -> tuple[str, ...]:
        """Every label mode an item carries: `labels` first, then the extra ones."""
        return tuple(dict.fromkeys((self.labels, *self.extra_labels)))

    @property
    def history(self) -> int:
        """Steps before t a window reads, at most: the ego's τ − 1, then up to 2 delays (a
        neighbour's window is built at t − d from scans it heard d steps before that)."""
        return self.past - 1 + 2 * (self.delay if self.max_delay is None else self.max_delay)
