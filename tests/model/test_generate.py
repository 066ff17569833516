"""The committed MJCF files are exactly what the generator writes from the parameter tables."""

from fingerexo_cli.model.generate import model_texts
from tests.conftest import MODELS


def test_committed_models_match_generator():
    for name, text in model_texts().items():
        assert (MODELS / name).read_text() == text, f"models/{name} is stale: run `fingerexo build-models`"
