"""Every file an MJCF model is made of, so that a result can be traced to all of them (the manifest's
``model_sha256``): the main file, the files it includes (``<include file>``, recursively, and
``<model file>`` in assets) and the asset files they name (meshes, skins, textures, height fields).

Paths resolve as MuJoCo resolves them: an include relative to the main file's folder; an asset file
relative to the compiler's ``meshdir`` (meshes, skins) or ``texturedir`` (textures, height fields), else
its ``assetdir``, each relative to the main file's folder (MuJoCo documentation, "compiler")."""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

_XML = ("include", "model")
_ASSET_DIR = {"mesh": "meshdir", "skin": "meshdir", "texture": "texturedir", "hfield": "texturedir"}


def model_files(path: Path | str) -> list[Path]:
    """The files of the model at ``path``, the main file first; files that do not exist are left out
    (MuJoCo reports them when it compiles). A mount file (YAML: the exoskeleton module on a host model,
    ``fingerexo_cli.model.hosted``) is followed by its host's files."""
    main = Path(path).resolve()
    if main.suffix in (".yaml", ".yml"):
        try:
            host = yaml.safe_load(main.read_text()).get("host")
        except (OSError, yaml.YAMLError, AttributeError):
            host = None
        hosted = model_files((main.parent / host).resolve()) if isinstance(host, str) else []
        return [main] + [f for f in hosted if f != main] if main.is_file() else hosted
    base = main.parent
    xml_files: list[Path] = []
    assets: list[tuple[str, str]] = []
    dirs: dict[str, str] = {}

    def visit(file: Path) -> None:
        if file in xml_files or not file.is_file():
            return
        xml_files.append(file)
        try:
            root = ET.parse(file).getroot()
        except (ET.ParseError, OSError):
            return
        for element in root.iter():
            name = element.get("file")
            if element.tag == "compiler":
                dirs.update({k: element.get(k) for k in ("meshdir", "texturedir", "assetdir") if element.get(k)})
            elif name and element.tag in _XML:
                visit((base / name).resolve())
            elif name and element.tag in _ASSET_DIR:
                assets.append((element.tag, name))

    visit(main)
    files = list(xml_files)
    for tag, name in assets:
        folder = dirs.get(_ASSET_DIR[tag], dirs.get("assetdir", ""))
        file = (base / folder / name).resolve()
        if file.is_file() and file not in files:
            files.append(file)
    return files


def model_sha256(path: Path | str) -> tuple[str, dict[str, str]]:
    """``(hash, {file: sha256})`` of the model's files (paths relative to the main file's folder). One
    file: its own SHA-256; several: the SHA-256 of their sorted ``path sha256`` lines."""
    files = model_files(path)
    base = Path(path).resolve().parent
    each = {os.path.relpath(f, base): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}
    if len(each) == 1:
        return next(iter(each.values())), each
    listing = "".join(f"{name} {digest}\n" for name, digest in sorted(each.items()))
    return hashlib.sha256(listing.encode()).hexdigest(), each
