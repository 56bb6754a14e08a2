"""The upper bounds of every size a user sets, in one place (docs/reliability.md lists them).

Each bound is far above what the paper runs and well inside what a 2-core laptop with
24 GiB of memory holds, so a mistyped size (`num_beams=10000000`, `rl.workers=10**20`) is
refused in one line before anything is allocated, forked or written, instead of running out
of memory, hitting the process limit or hanging. The config dataclasses check them in
`__post_init__` (coopuq.checks.integer's `maximum`).
"""

from __future__ import annotations

SEED = 2**31 - 1  # seeds are offset per episode and env and must stay inside torch's int64
BEAMS = 4096  # LiDAR beams per scan (paper: 720); a scan is BEAMS float32 per robot-step
ROBOTS = 32  # robots per world (paper: 3); pairwise perception grows with its square
PEDESTRIANS = 200  # pedestrians per world (paper: up to 15; dense_crowd 15)
EPISODE_STEPS = 100_000  # steps of an episode that is recorded or run (paper: 400, i.e. 40 s)
TRUNCATION = 10**9  # a world's max_steps only truncates (datasets set it this high: never)
EPISODES = 1_000_000  # episodes of one job or dataset split (paper: 1,000 per seed)
RENDER_SIZE = 4096  # pixels on a side of a rendered frame (paper preset: 640)
WIDTH = 4096  # channels or units of one network layer (paper: at most 128)
KERNEL = 15  # convolution kernel side (paper: 3 and 4)
LAYERS = 64  # residual blocks (paper: 2)
GRID = 1024  # cells on a side of an occupancy grid (paper: 64)
FRAMES = 100  # τ past or h future frames of a window (paper: 5 and 5), or steps of delay
CACHED_EPISODES = 1024  # episodes a window reader keeps in memory (default 64; ~4 MB each)
PROCESSES = 32  # worker processes of one job (data loaders, env workers, build workers)
DEVICES = 64  # accelerators one training job uses (Lightning's `devices`; paper: 1 GPU)
ENVS = 1024  # environments stepped together (paper: 10)
ROLLOUT = 50_000  # steps per environment per iteration (paper: 1,000)
BUFFER_STEPS = 50_000  # num_envs × rollout in the rollout buffer (paper: 10,000; ~15 GB of maps)
EPOCHS = 1000  # passes over one rollout per update (paper: 5)
HISTORY = 10_000  # iterations a controller looks back (the PID λ's d_delay; OmniSafe: 10)
SAMPLES = 256  # forecasts drawn per robot-step (paper: 8 in training, 16 in Table I)
LENGTH = 1000.0  # m, any length of the world: arena sides, ranges, radii, spacings, noise
DT = 1.0  # s, the simulator's step and the cost's Δt (paper: 0.1)
DURATION = 1e6  # s, any other duration a user sets (behaviour segments; ~11 days)
SPEED = 100.0  # m/s, any speed or acceleration limit of the simulator (paper: 1 to 2 m/s)
REWARD = 1e6  # the magnitude of any reward or cost constant (paper: at most 15)
LEARNING_RATE = 10.0  # any optimiser's learning rate (paper: 5e-4; λ's 0.035)
COEFFICIENT = 1e6  # any other loss weight, gain, clip or norm of an optimiser (paper: at most 10)
LOG_STD = 20.0  # the magnitude of the policy's initial log standard deviation
