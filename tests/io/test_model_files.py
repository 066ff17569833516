"""``model_sha256`` covers every file a model is made of: a change to an included file or a mesh changes
it, a one-file model keeps its own SHA-256."""

from __future__ import annotations

import hashlib
import json

import mujoco

from fingerexo_cli.io.store import write_manifest
from fingerexo_cli.io.model_files import model_files, model_sha256
from tests.conftest import MODELS, shared_path

MAIN = """<mujoco><compiler meshdir="meshes"/><include file="parts/body.xml"/></mujoco>"""
BODY = """<mujoco><asset><mesh name="box" file="box.obj"/></asset>
<worldbody><body><joint name="a" type="hinge"/><geom type="mesh" mesh="box" mass="1"/></body></worldbody></mujoco>"""
BOX = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"


def _model(tmp_path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "meshes").mkdir()
    (tmp_path / "main.xml").write_text(MAIN)
    (tmp_path / "parts" / "body.xml").write_text(BODY)
    (tmp_path / "meshes" / "box.obj").write_text(BOX)
    mujoco.MjModel.from_xml_path(str(tmp_path / "main.xml"))       # a model MuJoCo compiles
    return tmp_path / "main.xml"


def _manifest_hash(tmp_path, model) -> str:
    write_manifest(tmp_path / "manifest.json", {"model": str(model)})
    return json.loads((tmp_path / "manifest.json").read_text())["model_sha256"]


def test_the_hash_changes_with_an_included_file_and_with_a_mesh(tmp_path):
    model = _model(tmp_path)
    assert {f.name for f in model_files(model)} == {"main.xml", "body.xml", "box.obj"}
    first = _manifest_hash(tmp_path, model)
    (tmp_path / "parts" / "body.xml").write_text(BODY.replace('mass="1"', 'mass="2"'))
    second = _manifest_hash(tmp_path, model)
    (tmp_path / "meshes" / "box.obj").write_text(BOX.replace("v 1 0 0", "v 2 0 0"))
    third = _manifest_hash(tmp_path, model)
    assert len({first, second, third}) == 3
    listed = json.loads((tmp_path / "manifest.json").read_text())["model_files"]
    assert set(listed) == {"main.xml", "parts/body.xml", "meshes/box.obj"}


def test_a_one_file_model_keeps_its_own_sha256():
    path = MODELS / "finger_exo.xml"
    assert model_sha256(path)[0] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_every_mesh_of_the_myosuite_hand_is_covered():
    path = shared_path("external", "myo_sim", "hand", "myohand.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    files = model_files(path)
    assert sum(f.suffix.lower() in (".stl", ".obj", ".msh") for f in files) == model.nmesh
