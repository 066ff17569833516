"""The only writer of results: Parquet (metrics), HDF5 (time series), JSON (manifest), and for studies
the append-only case journal and the per-case series spool.

Writes are atomic: each file is written to a temporary name in the same folder and renamed (the
journal is append-only instead: one flushed line per finished case).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import filelock
import h5py
import numpy as np
import pandas as pd

from fingerexo_cli.errors import OutputError
from fingerexo_cli.io.model_files import model_sha256

LOCK_FILE = ".fingerexo.lock"
HOLDER_FILE = ".fingerexo.lock.json"
DISK_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS, errno.EIO)

PACKAGES = ("fingerexo", "mujoco", "numpy", "scipy", "daqp", "osqp", "qpsolvers", "pandas", "pyarrow", "h5py",
            "pydantic")


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def git_revision(folder: Path | None = None) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder or Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except Exception:
        return "unknown"


def ensure_folder(out: Path | str) -> Path:
    """``out`` as a writable folder (created with its parents); an OS failure is one :class:`OutputError`
    line naming the path and the OS error."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"{out}: exists and is not a folder (--out needs a folder)") from None
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the output folder: {exc.strerror or exc}") from None
    if not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder (--out needs a folder)")
    if not os.access(out, os.W_OK | os.X_OK):
        raise OutputError(f"{out}: the output folder is not writable (permission denied)")
    return out


@contextlib.contextmanager
def claimed_folder(out: Path | str, command: str):
    """Hold ``out`` for one run: a lock (``filelock``) that a second writer finds taken and is refused
    with the holder's pid and command; the holder is recorded beside the lock while it runs. OS errors
    while writing inside become one :class:`OutputError` line (the disk full, permissions)."""
    out = ensure_folder(out)
    lock = filelock.FileLock(str(out / LOCK_FILE), timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise OutputError(f"{out}: in use by another fingerexo run ({_holder(out)}); wait for it to finish "
                          "or choose another --out") from None
    except OSError as exc:
        raise OutputError(f"{out}: cannot lock the output folder: {exc.strerror or exc}") from None
    holder = out / HOLDER_FILE
    try:
        with contextlib.suppress(OSError):
            holder.write_text(json.dumps({"pid": os.getpid(), "command": command, "argv": sys.argv,
                                          "since": time.strftime("%Y-%m-%d %H:%M:%S")}))
        try:
            yield out
        except OSError as exc:
            if exc.errno not in DISK_ERRNOS:
                raise
            raise OutputError(f"{exc.filename or out}: cannot write: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            holder.unlink()
        lock.release()


STAGING = ".staging-"
PREVIOUS = ".previous-"
_STAGED: dict[Path, Path] = {}          # staging folder -> the folder it is committed to


@contextlib.contextmanager
def committed_folder(out: Path | str, command: str):
    """:func:`claimed_folder`, committed whole: the run writes into a fresh sibling (``.NAME.staging-PID``)
    that replaces the folder's contents only once everything is written (renames, which need no disk
    space). A run that fails, or is interrupted, leaves the earlier result as it was, byte for byte, or
    no result; never a mix of two runs. Paths written inside refer to the sibling: :func:`final_path`
    gives their committed place (a relative path between two files inside is the same in both). Where the
    folder's parent takes no sibling (``--out .``, a parent not writable), the staging folder is a hidden
    one inside it, which the commit never counts as an output."""
    with claimed_folder(out, command) as real:
        staging = _staging_folder(real)
        _STAGED[staging] = real
        try:
            try:
                yield staging
            except OSError as exc:        # named where the user will look for it, not the staging folder
                if exc.errno not in DISK_ERRNOS:
                    raise
                where = final_path(exc.filename) if exc.filename else real
                raise OutputError(f"{where}: cannot write: {exc.strerror or exc}; the earlier result in "
                                  f"{real} is as it was") from None
            _swap_in(staging, real, command)
        finally:
            shutil.rmtree(staging, ignore_errors=True)


OUTPUTS_FILE = ".fingerexo.outputs.json"     # per command, what its last committed run wrote in the folder


def _sibling(real: Path, kind: str) -> Path:
    """Where a staging (or previous-contents) folder of ``real`` goes: beside it, or inside it where it has
    no parent of its own to hold one (``--out .``)."""
    resolved = real.resolve()
    if resolved.parent == resolved or real.name in ("", ".", ".."):
        return real / f".fingerexo{kind}{os.getpid()}"
    return real.parent / f".{real.name}{kind}{os.getpid()}"


def _staging_folder(real: Path) -> Path:
    """A fresh staging folder for ``real`` (a killed run's left over is removed first: we hold the lock)."""
    for where, pattern in ((real.parent, f".{real.name}{STAGING}*"), (real, f".fingerexo{STAGING}*")):
        for stale in where.glob(pattern):
            shutil.rmtree(stale, ignore_errors=True)
    staging = _sibling(real, STAGING)
    try:
        staging.mkdir()
    except PermissionError:                  # a parent that takes no new folder: stage inside
        staging = real / f".fingerexo{STAGING}{os.getpid()}"
        staging.mkdir()
    return staging


def _swap_in(staging: Path, real: Path, command: str) -> None:
    """Replace ``command``'s last outputs in ``real`` with ``staging``'s: the entries its last committed
    run wrote (``OUTPUTS_FILE``) and those this run writes move to a sibling, the new ones in, then the
    old ones are deleted; a failure while moving in puts the old ones back. Anything else in the folder
    (another command's outputs, ``plot`` beside a ``run``; a user's own files, ``--out data/`` beside
    the measured trials) is left as it is."""
    previous = staging.parent / (staging.name.replace(STAGING, PREVIOUS))      # beside the staging folder
    shutil.rmtree(previous, ignore_errors=True)
    previous.mkdir()
    record = real / OUTPUTS_FILE
    try:
        outputs = json.loads(record.read_text()) if record.is_file() else {}
        outputs = outputs if isinstance(outputs, dict) else {}
    except (OSError, ValueError):
        outputs = {}
    earlier = set(outputs.get(command, []))
    new = sorted(e.name for e in staging.iterdir())
    kept = {LOCK_FILE, HOLDER_FILE, OUTPUTS_FILE}
    old = [real / name for name in sorted(earlier | set(new))
           if name not in kept and "/" not in name and ((real / name).exists() or (real / name).is_symlink())]
    for entry in old:
        entry.rename(previous / entry.name)
    moved = []
    try:
        for name in new:
            (staging / name).rename(real / name)
            moved.append(real / name)
    except OSError:
        for entry in moved:
            entry.rename(staging / entry.name)
        for entry in old:
            (previous / entry.name).rename(entry)
        previous.rmdir()
        raise
    outputs = {c: [n for n in names if n not in new] for c, names in outputs.items() if c != command}
    outputs[command] = new                     # a name this run wrote is this command's now
    with contextlib.suppress(OSError):          # a missing record only keeps the next run from deleting these
        write_text(record, json.dumps(outputs, indent=1, sort_keys=True))
    shutil.rmtree(previous, ignore_errors=True)


def final_path(path: Path | str) -> Path:
    """Where ``path`` (written inside a :func:`committed_folder`, itself perhaps inside another) lies once
    the folders are committed."""
    path = Path(path)
    while True:                       # the innermost staging folder first: it lies inside the outer one
        inside = [s for s in _STAGED if path == s or s in path.parents]
        if not inside:
            return path
        staging = max(inside, key=lambda s: len(s.parts))
        path = _STAGED[staging] / path.relative_to(staging)


def _finalised(value):
    """``value`` with every string that names a path inside a staging folder named as committed (what a
    manifest records must still be true after the commit)."""
    if isinstance(value, dict):
        return {k: _finalised(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finalised(v) for v in value]
    if isinstance(value, (str, Path)) and _STAGED and STAGING in str(value):
        return str(final_path(value))
    return value


def _holder(out: Path) -> str:
    try:
        info = json.loads((out / HOLDER_FILE).read_text())
        return f"pid {info.get('pid')}, fingerexo {info.get('command')} since {info.get('since')}"
    except (OSError, ValueError):
        return "holder unknown"


def _atomic(path: Path):
    ensure_folder(path.parent)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextlib.contextmanager
def written(path: Path | str):
    """Write a file atomically: the caller writes the yielded temporary path (same folder), which then
    replaces ``path``; a failure leaves the old file or none, never half of one, and an OS error on the
    way (disk full, permissions) is one :class:`OutputError` line naming ``path``."""
    path = Path(path)
    tmp = _atomic(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno not in DISK_ERRNOS and not isinstance(exc, (PermissionError, IsADirectoryError,
                                                                 NotADirectoryError)):
            raise
        raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def write_text(path: Path, text: str) -> Path:
    """A text file written atomically (temp + rename): a failure leaves the old file or none, never half."""
    with written(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def save_figure(fig, path: Path, **savefig_kw) -> Path:
    """A matplotlib figure saved atomically (the format from ``path``'s suffix)."""
    path = Path(path)
    with written(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **savefig_kw)
    return path


def write_csv(path: Path, frame: pd.DataFrame, **to_csv_kw) -> Path:
    """A CSV table written atomically."""
    with written(path) as tmp:
        frame.to_csv(tmp, **to_csv_kw)
    return Path(path)


def write_table(path: Path, rows: list[dict]) -> None:
    with written(path) as tmp:
        pd.DataFrame(rows).to_parquet(tmp, index=False)


UNITS = {"time_s": "s", "q_rad": "rad", "q_ref_rad": "rad", "excitation": "1", "activation": "1",
         "force_N": "N", "active_force_N": "N", "reserve_torque_Nm": "N m", "joint_reaction_N": "N",
         "spring_force_N": "N"}


def unit_of(name: str) -> str:
    """A dataset's unit: the table above, else the name's unit suffix (_s, _rad, _N, _Nm, _m, _m_s)."""
    if name in UNITS:
        return UNITS[name]
    for suffix, unit in (("_m_s", "m/s"), ("_Nm", "N m"), ("_rad", "rad"), ("_N", "N"), ("_m", "m"), ("_s", "s")):
        if name.endswith(suffix):
            return unit
    return "1"


def write_series(path: Path, groups: dict[str, tuple[dict[str, np.ndarray], dict[str, list[str]]]],
                 group_attrs: dict[str, dict] | None = None) -> None:
    """``groups[name] = (arrays, column names per array)``: one HDF5 group per trial or case. Each dataset
    carries its ``units`` and its column names (``columns``, JSON); ``time_s`` is the dimension scale of
    every dataset's first axis; ``group_attrs[name]`` (a case's swept parameters) become the group's
    attributes."""
    with written(path) as tmp, h5py.File(tmp, "w") as f:
        for group_name, (arrays, attrs) in groups.items():
            write_group(f, group_name, arrays, attrs, (group_attrs or {}).get(group_name, {}))


def write_group(f: h5py.File, group_name: str, arrays: dict[str, np.ndarray], attrs: dict[str, list[str]],
                group_attrs: dict | None = None) -> None:
    """One trial's or case's group of :func:`write_series` into the open file ``f`` (its root for ``""``)."""
    group = f.create_group(group_name) if group_name else f
    for key, value in (group_attrs or {}).items():
        group.attrs[key] = value if isinstance(value, (int, float, str, bool)) else json.dumps(value)
    datasets = {}
    for key, value in arrays.items():
        array = np.asarray(value)
        # chunked gzip only pays for large arrays: a decimated study case is 40 rows per dataset,
        # where the chunk index costs more than the data (the 2592-case grid: 123 MB with gzip, ~57 MB plain)
        options = dict(compression="gzip", compression_opts=4) if array.size >= 4096 else {}
        ds = group.create_dataset(key, data=array, **options)
        ds.attrs["units"] = unit_of(key)
        if key in attrs:
            ds.attrs["columns"] = json.dumps(list(attrs[key]))
        datasets[key] = ds
    _label_dimensions(group, attrs, datasets)


# second-axis dimension of each dataset: the names its columns hold (shared where datasets share them)
LABEL_DIMENSIONS = {"q_rad": "joint", "q_ref_rad": "joint", "final_q_rad": "joint",
                    "excitation": "actuator", "activation": "actuator", "final_activation": "actuator",
                    "force_N": "tendon_actuator", "active_force_N": "tendon_actuator",
                    "fiber_length_m": "muscle", "final_fiber_length_m": "muscle", "torque_Nm": "joint_actuator",
                    "reserve_torque_Nm": "reserve_joint", "joint_reaction_N": "reaction_joint", "spring_force_N": "spring",
                    "joint_angle_rad": "model_joint", "final_joint_angle_rad": "model_joint",
                    "residual_force_N": "residual_force", "residual_moment_Nm": "residual_moment"}
AXES = ("x", "y", "z")


def _label_dimensions(group, attrs: dict[str, list[str]], datasets: dict | None = None) -> None:
    """HDF5 dimension scales, so that every axis of every dataset is labelled (xarray reads a group in one
    line): ``time_s`` on the first axis (``final_time_s`` for the one-row end state), the column names on
    the second (a string dataset per :data:`LABEL_DIMENSIONS` entry), x/y/z on a reaction's third."""
    if datasets is None:
        datasets = {name: ds for name, ds in group.items() if isinstance(ds, h5py.Dataset)}
    time, final_time = datasets.get("time_s"), datasets.get("final_time_s")
    for scale, name in ((time, "time_s"), (final_time, "final_time_s")):
        if isinstance(scale, h5py.Dataset) and scale.ndim == 1:
            scale.make_scale(name)
    labels: dict[str, tuple] = {}

    def label(dim: str, names: list[str]):
        if dim not in labels:
            ds = group.create_dataset(dim, data=np.array(names, dtype=h5py.string_dtype()))
            ds.attrs["label_dimension"] = True
            ds.make_scale(dim)
            labels[dim] = (ds, list(names))
        return labels[dim]

    for name in sorted(datasets):            # HDF5's own (name) order, in which the labels were first given
        ds = datasets[name]
        shape = ds.shape
        if name in ("time_s", "final_time_s") or len(shape) == 0:
            continue
        first = final_time if name.startswith("final_") else time
        if isinstance(first, h5py.Dataset) and first.ndim == 1 and shape[0] == first.shape[0]:
            ds.dims[0].attach_scale(first)
        names = list(attrs.get(name, []))
        if len(shape) >= 2 and len(names) == shape[1]:
            dim = LABEL_DIMENSIONS.get(name, f"{name}_column")
            if dim in labels and labels[dim][1] != names:
                dim = f"{name}_column"
            ds.dims[1].attach_scale(label(dim, names)[0])
        if len(shape) == 3 and shape[2] == len(AXES):
            ds.dims[2].attach_scale(label("axis", list(AXES))[0])


def file_sha256(path: Path | str) -> str:
    """SHA-256 of a file (a model's, for the manifest): results can be traced to the exact model."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_manifest(path: Path, spec: dict, extra: dict | None = None) -> None:
    """The run's resolved spec, package versions, git revision, ``extra``, and the SHA-256 of the model
    it ran (the spec's ``model``, or its base trial's), over every file it includes
    (:mod:`fingerexo_cli.io.model_files`; listed in ``model_files`` where there are several)."""
    body = {"spec": spec, "versions": package_versions(), "git_revision": git_revision()}
    body.update(extra or {})
    model = spec.get("model") or (body.get("base_trial") or {}).get("model")
    if isinstance(model, str) and Path(model).is_file():
        body["model_sha256"], files = model_sha256(model)
        if len(files) > 1:
            body["model_files"] = files
    write_text(path, json.dumps(_finalised(body), indent=2, default=str))


def read_series(path: Path) -> dict[str, tuple[dict[str, np.ndarray], dict[str, list[str]]]]:
    """Read back a series file written by :func:`write_series` (one group per case; a single trial's
    datasets at the file's root come back as the group ``""``)."""
    groups: dict[str, tuple[dict[str, np.ndarray], dict[str, list[str]]]] = {}
    with h5py.File(path, "r") as f:
        root = {key: ds for key, ds in f.items() if isinstance(ds, h5py.Dataset) and not _is_label(ds)}
        if root:
            groups[""] = ({key: ds[()] for key, ds in root.items()},
                          {key: json.loads(ds.attrs["columns"]) for key, ds in root.items() if "columns" in ds.attrs})
        for name, group in f.items():
            if not isinstance(group, h5py.Group):
                continue
            data = {key: ds for key, ds in group.items() if not _is_label(ds)}
            arrays = {key: ds[()] for key, ds in data.items()}
            attrs = {key: json.loads(ds.attrs["columns"]) for key, ds in data.items() if "columns" in ds.attrs}
            groups[name] = (arrays, attrs)
    return groups


def _is_label(ds) -> bool:
    """A dimension's labels (written by :func:`_label_dimensions`), not a series."""
    return bool(ds.attrs.get("label_dimension", False))


class Journal:
    """Append-only JSON-lines log of finished cases (``DIR/.journal.jsonl``): one line per case, flushed
    as it is written, so a crash loses at most the line being written."""

    def __init__(self, path: Path, fresh: bool = False):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "w" if fresh else "a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self._file.write(json.dumps(record, default=_json_default) + "\n")
        self._file.flush()

    def sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self.sync()
            self._file.close()


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def read_journal(path: Path) -> list[dict]:
    """The journal's records in order; a torn last line (crash mid-write) is skipped."""
    records = []
    if not Path(path).is_file():
        return records
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return records


def write_case_series(folder: Path, name: str, arrays: dict[str, np.ndarray], attrs: dict[str, list[str]]) -> None:
    """Spool one case's series to ``folder/name.npz`` (atomic) until they are gathered into series.h5."""
    path = Path(folder) / f"{name}.npz"
    with written(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, __columns__=np.array(json.dumps(attrs)), **arrays)


def read_case_series(path: Path) -> tuple[dict[str, np.ndarray], dict[str, list[str]]]:
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files if key != "__columns__"}
        attrs = json.loads(str(data["__columns__"])) if "__columns__" in data.files else {}
    return arrays, attrs
