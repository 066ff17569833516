"""Reference moment-arm data: the CSV format, its validation, and grouping into curves and checks.

Format (one header line, comma separated)::

    muscle,joint,angle_deg,moment_arm_mm,source
    FDPI,mcp,30,10.5,myohand_2cef8854_model_derived
    FDPI,dip,,6.5,ketchum1978

* ``muscle``: an actuator of the model with a tendon transmission (FDSI, FDPI, EDCI, EIP, TFD, TFP, TE);
* ``joint``: a joint that muscle's path spans (mcp, pip, dip);
* ``angle_deg``: the joint angle of the sweep (the other joints at 0), within the joint's range;
  blank for a single angle-independent value (e.g. Ketchum 1978's constants);
* ``moment_arm_mm``: mm, + = flexion;
* ``source``: a short label; ``data/moment_arms/README.md`` says where each shipped label comes from.
* Optional columns ``kind`` and ``note`` are read and ignored (``fingerexo moment-arms`` writes ``kind``,
  so its output is valid data). Any other column is an error.

Grouping: rows of one (muscle, joint, source) form a *curve* when there are two or more of them and a
*check* when there is one. Curves of several sources for the same (muscle, joint) are pooled into one
fit, as the paper pooled normalised data sets (§3.3.1); checks are compared, never fitted.

Normalisation (§3.3.1): moment arms of a data set measured on a finger of total length L_data are
multiplied by L_model / L_data (``scale``).

Every problem is a :class:`~fingerexo_cli.errors.DataError` with one line: file, row (data rows count
from 1; the header is line 1) and column, and what is allowed.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import mujoco

from fingerexo_cli.errors import DataError
from fingerexo_cli.workflows.fidelity.moment_arms import ANGLE_TOL_DEG, COLUMNS, joint_range_deg, tendon_actuators

OPTIONAL_COLUMNS = ("kind", "note")
MAX_MOMENT_ARM_MM = 50.0    # a finger tendon's moment arm is 1-20 mm (Holzbaur et al. 2005; Ketchum et al. 1978)


@dataclass(frozen=True)
class Point:
    """One row of a moment-arm CSV."""

    muscle: str
    joint: str
    angle_deg: float | None
    moment_arm_mm: float
    source: str
    file: str
    row: int

    @property
    def where(self) -> str:
        return f"{self.file}: row {self.row} (line {self.row + 1})"


@dataclass(frozen=True)
class Curve:
    """Pooled multi-angle data of one (muscle, joint): what the polynomial is fitted to."""

    muscle: str
    joint: str
    angles_deg: tuple[float, ...]
    moment_arms_mm: tuple[float, ...]
    sources: tuple[str, ...]


def _number(text: str, point_where: str, column: str, allowed: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{point_where}, column '{column}': not a number: {text!r} ({allowed})") from None
    if not math.isfinite(value):
        raise DataError(f"{point_where}, column '{column}': not a finite number: {text!r} ({allowed})")
    return value


def read_csv(path: Path | str, scale: float = 1.0) -> list[Point]:
    """Read and check the format of one moment-arm CSV (not yet against a model); moment arms are
    multiplied by ``scale`` (finger-length normalisation)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: moment-arm data file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.start} is 0x{exc.object[exc.start]:02x}): save the "
                        "CSV as UTF-8") from None
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise DataError(f"{path}: empty file (expected a header line: {','.join(COLUMNS)})")
    reader = csv.reader(lines)
    header = [h.strip() for h in next(reader)]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(repr(c) for c in missing)} "
                        f"(required: {', '.join(COLUMNS)}; header read: {','.join(header)})")
    unknown = [c for c in header if c not in COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise DataError(f"{path}: unknown column {unknown[0]!r} "
                        f"(allowed: {', '.join(COLUMNS + OPTIONAL_COLUMNS)})")
    index = {name: header.index(name) for name in COLUMNS}
    points = []
    for row_number, fields in enumerate(reader, start=1):
        if not any(f.strip() for f in fields):
            continue
        where = f"{path}: row {row_number} (line {row_number + 1})"
        if len(fields) != len(header):
            raise DataError(f"{where}: expected {len(header)} fields ({','.join(header)}), got {len(fields)}")
        value = {name: fields[i].strip() for name, i in index.items()}
        for column in ("muscle", "joint", "moment_arm_mm", "source"):
            if not value[column]:
                raise DataError(f"{where}, column '{column}': empty (every row needs muscle, joint, "
                                f"moment_arm_mm and source; angle_deg may be blank for a single value)")
        angle = None if not value["angle_deg"] else _number(
            value["angle_deg"], where, "angle_deg", "degrees, or blank for a single angle-independent value")
        arm = _number(value["moment_arm_mm"], where, "moment_arm_mm", "mm, + = flexion")
        if abs(arm) > MAX_MOMENT_ARM_MM:
            raise DataError(f"{where}, column 'moment_arm_mm': {arm:g} mm is not a finger tendon's moment arm "
                            f"(|r| <= {MAX_MOMENT_ARM_MM:g} mm; a unit error?)")
        if angle is not None and abs(angle) > 180.0:
            raise DataError(f"{where}, column 'angle_deg': {angle:g} deg outside [-180, 180] (degrees, not radians x 100?)")
        points.append(Point(value["muscle"], value["joint"], angle, arm * scale, value["source"],
                            str(path), row_number))
    if not points:
        raise DataError(f"{path}: no data rows (header: {','.join(header)})")
    groups: dict[tuple[str, str, str], list[Point]] = defaultdict(list)
    for point in points:
        groups[(point.muscle, point.joint, point.source)].append(point)
    for group in groups.values():
        if len(group) > 1:
            blank = next((p for p in group if p.angle_deg is None), None)
            if blank is not None:
                raise DataError(f"{blank.where}, column 'angle_deg': blank, but source {blank.source!r} has "
                                f"{len(group)} rows for {blank.muscle} at {blank.joint} (blank is allowed only "
                                f"for a single angle-independent value)")
    return points


def check_against_model(points: list[Point], model: mujoco.MjModel, model_name: str = "the model") -> None:
    """Muscle names, joints and angles must exist in ``model``: one-line DataError otherwise."""
    actuators = {a.name: a for a in tendon_actuators(model)}
    for p in points:
        if p.muscle not in actuators:
            raise DataError(f"{p.where}, column 'muscle': unknown muscle {p.muscle!r} ({model_name} has "
                            f"tendon actuators: {', '.join(actuators) or 'none'})")
        spans = actuators[p.muscle].joints
        if p.joint not in spans:
            raise DataError(f"{p.where}, column 'joint': {p.muscle} does not span joint {p.joint!r} "
                            f"(allowed for {p.muscle}: {', '.join(spans)})")
        if p.angle_deg is not None:
            lo, hi = joint_range_deg(model, p.joint)
            if not lo - ANGLE_TOL_DEG <= p.angle_deg <= hi + ANGLE_TOL_DEG:
                raise DataError(f"{p.where}, column 'angle_deg': {p.angle_deg:g} deg is outside joint "
                                f"{p.joint!r}'s range {lo:.1f}..{hi:.1f} deg")


def split_curves_and_checks(points: list[Point]) -> tuple[dict[tuple[str, str], Curve], list[Point]]:
    """Curves (pooled per (muscle, joint), sorted by angle) and single-value checks."""
    groups: dict[tuple[str, str, str], list[Point]] = defaultdict(list)
    for point in points:
        groups[(point.muscle, point.joint, point.source)].append(point)
    pooled: dict[tuple[str, str], list[Point]] = defaultdict(list)
    checks = []
    for (muscle, joint, _source), group in groups.items():
        if len(group) == 1:
            checks.append(group[0])
        else:
            pooled[(muscle, joint)].extend(group)
    curves = {}
    for key, group in pooled.items():
        group = sorted(group, key=lambda p: p.angle_deg)
        if len({p.angle_deg for p in group}) < 2:
            raise DataError(f"{group[0].where}: {key[0]} at {key[1]} has {len(group)} rows at one angle "
                            f"(a curve needs at least 2 distinct angles; a check is a single row)")
        curves[key] = Curve(key[0], key[1], tuple(p.angle_deg for p in group),
                            tuple(p.moment_arm_mm for p in group), tuple(sorted({p.source for p in group})))
    return curves, checks
