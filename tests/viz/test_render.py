"""Offscreen still of the coupled model: a real picture, or a skip where there is no OpenGL.

The render runs in a fresh interpreter (the CLI): MuJoCo picks its OpenGL backend from MUJOCO_GL when
it is first imported, and other test modules import mujoco before this one.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

MODEL = Path(__file__).resolve().parents[2] / "models" / "finger_exo.xml"


def test_render_still_writes_a_nonuniform_png(tmp_path):
    from PIL import Image

    out = tmp_path / "finger_exo.png"
    proc = subprocess.run([sys.executable, "-m", "fingerexo_cli.cli", "render", str(MODEL), "--out", str(out),
                           "--width", "160", "--height", "120"], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "cannot create the renderer" in proc.stderr:
        pytest.skip(f"no offscreen OpenGL renderer: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    assert out.is_file()
    pixels = np.asarray(Image.open(out))
    assert pixels.shape[:2] == (120, 160)
    assert pixels.std() > 0


def _render(tmp_path, name, *args):
    out = tmp_path / name
    proc = subprocess.run([sys.executable, "-m", "fingerexo_cli.cli", "render", *args, "--out", str(out),
                           "--width", "160", "--height", "120"], capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "cannot create the renderer" in proc.stderr:
        pytest.skip(f"no offscreen OpenGL renderer: {proc.stderr.strip()}")
    return proc, out


def test_render_camera_and_focus(tmp_path):
    """--focus frames one body's subtree (a different picture from the default framing); --camera names a
    camera of the model, and a name it does not have is one line listing what it has."""
    from PIL import Image

    proc, auto = _render(tmp_path, "auto.png", str(MODEL))
    assert proc.returncode == 0, proc.stderr
    proc, focused = _render(tmp_path, "focus.png", str(MODEL), "--focus", "distph")
    assert proc.returncode == 0, proc.stderr
    a, b = (np.asarray(Image.open(p), dtype=float) for p in (auto, focused))
    assert np.abs(a - b).mean() > 1.0
    proc, _ = _render(tmp_path, "x.png", str(MODEL), "--camera", "nope")
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "no camera of that name" in lines[0], proc.stderr
    proc, _ = _render(tmp_path, "y.png", str(MODEL), "--focus", "nobody")
    assert proc.returncode == 2 and "no body of that name" in proc.stderr
