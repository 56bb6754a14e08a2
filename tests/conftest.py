import os
from pathlib import Path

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
