"""Offscreen pictures of the finger-exoskeleton model: a still (PNG) or a trial replayed (GIF).

Rendering needs an OpenGL context without a window: with no ``DISPLAY`` this module selects
``MUJOCO_GL=osmesa`` (``apt-get install libosmesa6``) unless ``MUJOCO_GL`` is already set (e.g. ``egl``).
MuJoCo reads ``MUJOCO_GL`` once, when it is first imported: if something imported mujoco before this
module, set ``MUJOCO_GL`` in the environment before Python starts.
The camera looks at the finger's geoms, not ``model.stat.center``: the muscle paths start at forearm
sites about 0.3 m proximal, which would pull the centre and extent away from the 10 cm finger.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

MUJOCO_IMPORTED_EARLIER = "mujoco" in sys.modules  # then MUJOCO_GL set below comes too late
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "osmesa")

from fingerexo_cli.errors import DataError, FingerexoError, ModelError  # noqa: E402

try:
    import mujoco  # noqa: E402  (after MUJOCO_GL is chosen)
except Exception as exc:   # e.g. MUJOCO_GL=osmesa without libosmesa6: PyOpenGL fails inside mujoco's import
    raise FingerexoError(f"cannot create the renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL', 'unset')}: "
                         f"{' '.join(str(exc).split()) or type(exc).__name__}); offscreen rendering needs "
                         "MUJOCO_GL=osmesa (apt-get install libosmesa6) or MUJOCO_GL=egl") from None
import h5py  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402
from fingerexo_cli.io.store import written  # noqa: E402
from fingerexo_cli.model.build import load_model, one_line  # noqa: E402

STILL_POSE_DEG = {"mcp": 30.0, "pip": 40.0, "dip": 25.0}
CAMERA_AZIMUTH_DEG = 120.0
CAMERA_ELEVATION_DEG = -30.0
CAMERA_MARGIN = 0.8  # distance = MARGIN * (distance at which the bounding sphere fills the view)
# Groups 0-2: bones, exoskeleton links and cuffs, exo sites. Group 3 (translucent wrap cylinders and
# their side sites) would hide the springs k1-k4 and the exo tendons; group 4 holds muscle via points.
GEOM_GROUPS_SHOWN = (0, 1, 2)
SITE_GROUPS_SHOWN = (0, 1, 2)
GL_HINT = "offscreen rendering needs MUJOCO_GL=osmesa (apt-get install libosmesa6) or MUJOCO_GL=egl"




def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    if width < 1 or height < 1:
        raise FingerexoError(f"image size must be at least 1x1 pixels, got --width {width} --height {height}")
    # The offscreen buffer must hold the image; enlarge it rather than fail on big requests.
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        gl = os.environ.get("MUJOCO_GL", "unset")
        late = (" (mujoco was imported before fingerexo_cli.viz.render: export MUJOCO_GL before starting Python)"
                if MUJOCO_IMPORTED_EARLIER else "")
        raise FingerexoError(f"cannot create the renderer (MUJOCO_GL={gl}: {one_line(exc)}); "
                             f"{GL_HINT}{late}") from None


def scene_option() -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 1
    for group in range(mujoco.mjNGROUP):
        opt.geomgroup[group] = group in GEOM_GROUPS_SHOWN
        opt.sitegroup[group] = group in SITE_GROUPS_SHOWN
    return opt


def framed_geoms(model: mujoco.MjModel, focus: str | None = None) -> np.ndarray:
    """The geoms a camera frames: the shown geoms of ``focus``'s subtree (a body name), else of every body
    that moves (the moving parts of any model: a whole-arm mesh welded to the world would make a hand a
    speck), else every shown geom."""
    shown = np.isin(model.geom_group, GEOM_GROUPS_SHOWN)
    if focus is not None:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, focus)
        if body < 0:
            names = [model.body(i).name for i in range(1, min(model.nbody, 8))]
            raise ModelError(f"--focus {focus!r}: the model has no body of that name (bodies: {', '.join(names)}, ...)")
        inside = np.zeros(model.nbody, dtype=bool)
        for b in range(model.nbody):             # a body's parents come before it
            inside[b] = b == body or (b > 0 and inside[model.body_parentid[b]])
        chosen = shown & inside[model.geom_bodyid]
    else:
        chosen = shown & (model.body_weldid[model.geom_bodyid] != 0)
    return chosen if chosen.any() else shown


def geom_bounds(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box around the bounding spheres of ``geoms`` (default :func:`framed_geoms`), world frame."""
    geoms = framed_geoms(model) if geoms is None else geoms
    rbound = model.geom_rbound[geoms, None]
    return (np.min(data.geom_xpos[geoms] - rbound, axis=0),
            np.max(data.geom_xpos[geoms] + rbound, axis=0))


def model_camera(model: mujoco.MjModel, name: str) -> mujoco.MjvCamera:
    """One of the model's own cameras (``<camera name=...>``)."""
    camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if camera_id < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ModelError(f"--camera {name!r}: the model has no camera of that name (cameras: "
                         f"{', '.join(names) or 'none'}; or 'auto')")
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = camera_id
    return cam


def finger_camera(model: mujoco.MjModel, lo: np.ndarray, hi: np.ndarray, azimuth_deg: float = CAMERA_AZIMUTH_DEG,
                  elevation_deg: float = CAMERA_ELEVATION_DEG) -> mujoco.MjvCamera:
    """Free camera looking at the centre of the box ``lo``-``hi``, far enough to see all of it."""
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    half_fovy = math.radians(model.vis.global_.fovy) / 2
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = 0.5 * (lo + hi)
    cam.distance = CAMERA_MARGIN * radius / math.sin(half_fovy)
    cam.azimuth = azimuth_deg
    cam.elevation = elevation_deg
    return cam


@dataclass(frozen=True)
class View:
    """Where the camera looks: a model camera by name, or 'auto' (a free camera framing the moving parts,
    or ``focus``'s subtree, from ``azimuth_deg`` / ``elevation_deg``)."""

    camera: str = "auto"
    focus: str | None = None
    azimuth_deg: float = CAMERA_AZIMUTH_DEG
    elevation_deg: float = CAMERA_ELEVATION_DEG

    def make(self, model: mujoco.MjModel, lo: np.ndarray, hi: np.ndarray) -> mujoco.MjvCamera:
        if self.camera != "auto":
            return model_camera(model, self.camera)
        return finger_camera(model, lo, hi, self.azimuth_deg, self.elevation_deg)


def set_joints(model: mujoco.MjModel, data: mujoco.MjData, values_rad: dict[str, float]) -> None:
    for name, value in values_rad.items():
        joint_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if joint_id >= 0:
            data.qpos[model.jnt_qposadr[joint_id]] = value


def render_still(model_path: Path, out: Path, width: int, height: int, view: View = View()) -> None:
    """Write a PNG of the model in a mildly flexed pose (MCP 30, PIP 40, DIP 25 degrees)."""
    model = load_model(model_path)
    data = mujoco.MjData(model)
    set_joints(model, data, {name: math.radians(deg) for name, deg in STILL_POSE_DEG.items()})
    mujoco.mj_forward(model, data)
    camera = view.make(model, *geom_bounds(model, data, framed_geoms(model, view.focus)))
    with make_renderer(model, width, height) as renderer:
        renderer.update_scene(data, camera=camera, scene_option=scene_option())
        pixels = renderer.render()
    with written(out) as tmp:
        Image.fromarray(pixels).save(tmp, format=Image.registered_extensions().get(Path(out).suffix.lower(), "PNG"))


def read_joint_series(series_path: Path) -> tuple[np.ndarray, list[str], np.ndarray]:
    """``(time_s, joint names, q_rad[frame, joint])`` from a trial's series.h5."""
    series_path = Path(series_path)
    if not series_path.is_file():
        raise DataError(f"{series_path}: series file not found")
    try:
        with h5py.File(series_path, "r") as f:
            time_s = np.asarray(f["time_s"][()], dtype=float)
            q_rad = np.asarray(f["q_rad"][()], dtype=float)
            columns = json.loads(f["q_rad"].attrs["columns"])
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise DataError(f"{series_path}: not a readable trial series (need time_s and q_rad with "
                        f"a 'columns' attribute): {type(exc).__name__}: {one_line(exc)}") from None
    if q_rad.ndim != 2 or q_rad.shape != (time_s.size, len(columns)) or time_s.size == 0:
        raise DataError(f"{series_path}: q_rad has shape {q_rad.shape}, expected ({time_s.size}, {len(columns)})")
    return time_s, list(columns), q_rad


def render_animation(model_path: Path, series_path: Path, out: Path, width: int, height: int,
                     fps: int = 25, view: View = View()) -> None:
    """Write an animated GIF of a trial: the joints in series.h5 ``q_rad``, resampled to ``fps``."""
    if fps < 1:
        raise FingerexoError(f"fps must be at least 1, got {fps}")
    model = load_model(model_path)
    time_s, columns, q_rad = read_joint_series(series_path)
    unknown = [name for name in columns if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) < 0]
    if unknown:
        raise ModelError(f"{model_path}: no joint {', '.join(unknown)} (named in {series_path} q_rad)")
    # One frame per 1/fps seconds: the first sample at or after each frame time.
    frame_times = np.arange(time_s[0], time_s[-1] + 1e-9, 1.0 / fps)
    rows = np.clip(np.searchsorted(time_s, frame_times), 0, time_s.size - 1)

    data = mujoco.MjData(model)
    # One fixed camera for the whole clip, framing every pose the finger takes.
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    geoms = framed_geoms(model, view.focus)
    for row in rows:
        set_joints(model, data, dict(zip(columns, q_rad[row])))
        mujoco.mj_forward(model, data)
        frame_lo, frame_hi = geom_bounds(model, data, geoms)
        lo, hi = np.minimum(lo, frame_lo), np.maximum(hi, frame_hi)
    camera = view.make(model, lo, hi)
    option = scene_option()
    frames = []
    with make_renderer(model, width, height) as renderer:
        for row in rows:
            set_joints(model, data, dict(zip(columns, q_rad[row])))
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera, scene_option=option)
            frames.append(Image.fromarray(renderer.render()))
    with written(out) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=round(1000 / fps),
                       loop=0, optimize=True)
