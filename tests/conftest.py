import os
from pathlib import Path

import pytest

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def fixtures_dir() -> Path:
    """The shared test fixtures: $COOPUQ_FIXTURES, else ../shared/fixtures beside the project.

    Tests that need them skip (with this path in the reason) where the folder is absent, as on
    a user's checkout without shared/.
    """
    configured = os.environ.get("COOPUQ_FIXTURES")
    return Path(configured) if configured else PROJECT_ROOT.parent / "shared" / "fixtures"


REAL_FIXTURES = fixtures_dir() / "real"


@pytest.fixture
def one_torch_thread():
    """Small torch work on a shared 2-core machine: one thread is several times faster than
    two (OpenMP barriers); restores the count after the test."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def keep_torch_threads():
    """Jobs set torch's thread count for the process (`threads`); restore it after the test."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)
