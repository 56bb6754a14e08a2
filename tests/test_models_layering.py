"""The layering rule below Lightning: `coopuq.models` (the predictors and loading a trained one)
imports neither Lightning nor anything above the models, so `rl/` can load a predictor without
them."""

from pathlib import Path

import coopuq.models
from tests import test_sim_layering as layering

FORBIDDEN = (
    "lightning",
    "pytorch_lightning",
    "coopuq.lit",
    "coopuq.jobs",
    "coopuq.pipeline",
    "coopuq.rl",
    "coopuq.report",
)
MODELS_DIR = Path(coopuq.models.__file__).parent


def forbidden_imports(path: Path) -> list[str]:
    return layering.forbidden_imports(path, "coopuq.models", FORBIDDEN)


def test_models_import_neither_lightning_nor_the_layers_above():
    modules = sorted(MODELS_DIR.glob("*.py"))
    assert "checkpoint.py" in {p.name for p in modules}  # loading a predictor lives here
    offenders = {p.name: bad for p in modules if (bad := forbidden_imports(p))}
    assert offenders == {}


def test_the_walk_catches_lightning_in_every_spelling(tmp_path):
    for source in (
        "import lightning as L\n",
        "from lightning.pytorch import Trainer\n",
        "def f():\n    from coopuq.lit.train import TrainConfig\n",
        "from coopuq import lit\n",
        "from ..lit import module\n",
        "import pytorch_lightning\n",
    ):
        path = tmp_path / "m.py"
        path.write_text(source)
        assert forbidden_imports(path), source
    path.write_text("import torch\nfrom coopuq.models.sogmp import PredictorConfig\n")
    assert forbidden_imports(path) == []
