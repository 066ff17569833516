"""Offscreen still of the coupled model: a real picture, or a skip where there is no OpenGL."""

from pathlib import Path

import numpy as np
import pytest

from fingerexo_cli.errors import FingerexoError

MODEL = Path(__file__).resolve().parents[1] / "models" / "finger_exo.xml"


def test_render_still_writes_a_nonuniform_png(tmp_path):
    from PIL import Image

    from fingerexo_cli import render

    model = render.load_model(MODEL)
    try:
        render.make_renderer(model, 64, 48).close()
    except FingerexoError as exc:
        pytest.skip(f"no offscreen OpenGL renderer: {exc}")

    out = tmp_path / "finger_exo.png"
    render.render_still(MODEL, out, 160, 120)
    assert out.is_file()
    pixels = np.asarray(Image.open(out))
    assert pixels.shape[:2] == (120, 160)
    assert pixels.std() > 0
