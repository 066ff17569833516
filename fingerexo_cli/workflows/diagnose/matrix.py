"""The identification matrix: every effect of the library, hidden at two magnitudes in synthetic trials
at two sensor-noise levels, then diagnosed; used by the tests (a representative part) and by
``benchmarks/bench_diagnose.py`` (all of it); part of the package so that both import it as a module.

A case passes when ``diagnose`` names the right effect at the right location, the fitted effect's
curve (torque-angle, torque-velocity, force-tension or its parameter) is within CURVE_TOLERANCE RMS of
the true one, and the held-out gap against the noise-free truth shrinks by at least GAP_SHRINK.

Magnitudes are chosen to be physically plausible for a finger rig and to move some output by ~0.5-5
deg: below the smaller one an effect hides under 1 deg of sensor noise.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.signal import savgol_filter

from fingerexo_cli.model import anatomy
from fingerexo_cli.model.effects import EffectInstance, family_of
from fingerexo_cli.model.generate import exo_model_text
from fingerexo_cli.workflows.diagnose.evaluate import residuals
from fingerexo_cli.workflows.diagnose.identify import diagnose
from fingerexo_cli.workflows.diagnose.selection import EXPLAINED_FACTOR
from fingerexo_cli.workflows.diagnose.verify import verdict_label
from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.workflows.diagnose.synth import synthesize

CURVE_TOLERANCE = 0.20
GAP_SHRINK = 0.70
NOISE_LEVELS_DEG = (0.2, 1.0)
FIT_SEEDS = (11, 12)
HELDOUT_SEED = 13


def rig_model() -> mujoco.MjModel:
    """The virtual rig the matrix is sized for: the rocking topology at its prior design values
    (``anatomy.Design`` before calibration), whose finger 1-2 N cable tensions move through its range and
    whose links rock on strap hinges (interface compliance). On the calibrated default model (10x more
    loaded: its rig multisines drive PIP into its stop) the matrix runs with pose-path inputs
    (``input_design="poses"``, :mod:`.poses`) at the rig's magnitudes (docs/tutorials/diagnose.md)."""
    return mujoco.MjModel.from_xml_string(rig_text())


def rig_text() -> str:
    """The rig's MJCF (:func:`rig_model`), for edits of the truth (:data:`OUTSIDE_LIBRARY`)."""
    return exo_model_text(anatomy.Design(topology="rocking"))


@dataclass(frozen=True)
class MatrixCase:
    name: str
    location: str
    small: dict[str, float]
    large: dict[str, float]

    def instance(self, magnitude: str) -> EffectInstance:
        return EffectInstance(self.name, self.location, dict(self.small if magnitude == "small" else self.large))


CASES = (
    MatrixCase("nonlinear_passive_stiffness", "pip", {"k_ext_Nm": 0.005, "k_flex_Nm": 0.005, "width_rad": 0.3},
               {"k_ext_Nm": 0.015, "k_flex_Nm": 0.015, "width_rad": 0.3}),
    MatrixCase("nonlinear_passive_stiffness_cubic", "pip", {"k3_Nm_per_rad3": 0.0025}, {"k3_Nm_per_rad3": 0.007}),
    MatrixCase("joint_damping", "mcp", {"c_Nms": 1e-3, "exponent": 1.0}, {"c_Nms": 3e-3, "exponent": 1.0}),
    MatrixCase("coulomb_friction", "dip", {"f_Nm": 6e-4}, {"f_Nm": 1.5e-3}),
    MatrixCase("coulomb_friction_stribeck", "dip", {"f_Nm": 6e-4, "ratio": 2.5, "v_s_rad_s": 0.3},
               {"f_Nm": 1.5e-3, "ratio": 2.5, "v_s_rad_s": 0.3}),
    MatrixCase("tendon_friction", "TFP", {"mu": 0.1}, {"mu": 0.3}),
    MatrixCase("tendon_friction_capstan", "TFP", {"mu_wrap": 0.2}, {"mu_wrap": 0.6}),
    MatrixCase("actuator_inertia", "mcp", {"inertia_kgm2": 5e-5}, {"inertia_kgm2": 1.5e-4}),
    MatrixCase("interface_compliance", "exo_mid", {"k_Nm_per_rad": 0.01}, {"k_Nm_per_rad": 0.03}),
    MatrixCase("interface_compliance_deadband", "exo_mid", {"k_Nm_per_rad": 0.02, "play_rad": 0.03},
               {"k_Nm_per_rad": 0.05, "play_rad": 0.05}),
    MatrixCase("joint_offset", "pip", {"delta_rad": 0.05}, {"delta_rad": 0.15}),
    MatrixCase("segment_mass", "midph", {"scale": 2.0}, {"scale": 4.0}),
    MatrixCase("segment_mass_com", "midph", {"scale": 2.0, "com_shift_m": 0.004}, {"scale": 4.0, "com_shift_m": 0.006}),
    MatrixCase("sensor_offset", "mcp", {"offset_rad": 0.03}, {"offset_rad": 0.08}),
    MatrixCase("sensor_offset_gain", "mcp", {"offset_rad": 0.03, "gain": 0.03}, {"offset_rad": 0.08, "gain": 0.05}),
    MatrixCase("cable_slack", "TE", {"slack_N": 0.2}, {"slack_N": 0.5}),
    MatrixCase("cable_slack_smooth", "TE", {"slack_N": 0.2}, {"slack_N": 0.5}),
    MatrixCase("passive_muscle_scale", "FDPI", {"scale": 2.0}, {"scale": 4.0}),
    MatrixCase("passive_muscle_shift", "FDPI", {"scale": 2.0, "shift": 0.015}, {"scale": 4.0, "shift": 0.03}),
)
CASE_BY_NAME = {c.name: c for c in CASES}


def visited(trial: MeasuredTrial) -> dict[str, np.ndarray]:
    """Series of a (noise-free) trial over which effect curves are compared: q_, v_, a_<joint>, T_<exo>."""
    dt = float(np.median(np.diff(trial.time_s)))
    out = {}
    for j, q in trial.angle_rad.items():
        out[f"q_{j}"] = q
        out[f"v_{j}"] = savgol_filter(q, 15, 3, deriv=1, delta=dt)
        out[f"a_{j}"] = savgol_filter(q, 15, 3, deriv=2, delta=dt)
    out.update({f"T_{e}": t for e, t in trial.tension_N.items()})
    return out


def curve_error(fitted: EffectInstance, true: EffectInstance, model: mujoco.MjModel, truth: MeasuredTrial) -> float:
    """RMS(fitted curve - true curve) / RMS(true curve) over the visited range (the true effect's axis: a
    fitted effect of another form of the same effect is compared on it)."""
    seen = visited(truth)
    axis = true.effect.curve_axis(seen, true.location)
    a = fitted.effect.curve(fitted.effect.defaults() | fitted.parameters, axis, model, fitted.location)
    b = true.effect.curve(true.effect.defaults() | true.parameters, axis, model, true.location)
    return float(np.sqrt(np.mean((a - b) ** 2)) / max(np.sqrt(np.mean(b**2)), 1e-300))


def lateral_band(spec: mujoco.MjSpec) -> None:
    """A PIP-DIP coupling spring (as the extensor's lateral bands couple the two joints): a fixed tendon
    q_pip - q_dip of 0.02 N m/rad, which no effect of the library expresses (each acts at one joint)."""
    band = spec.add_tendon(name="lateral_band", stiffness=[0.02, 0, 0])
    band.wrap_joint("pip", 1.0)
    band.wrap_joint("dip", -1.0)


def rolled_hand(spec: mujoco.MjSpec) -> None:
    """The hand rolled 30 deg about the forearm from palm-down (the finger's hinges lie along x): gravity
    tilted towards the hinge axes, its moment about each of them x cos 30; the inertia unchanged (the
    library's segment mass scales both)."""
    angle = np.deg2rad(30.0)
    g = float(np.linalg.norm(spec.option.gravity))
    spec.option.gravity = [g * np.sin(angle), 0.0, -g * np.cos(angle)]


TONE_N = 1.0


def flexor_tone(spec: mujoco.MjSpec) -> None:
    """Muscle tone: a steady 1 N pull of FDPI (an actuator of constant force along its tendon: a spastic
    flexor at rest), where the library has FDPI's passive force-length curve (length-dependent) and
    constant moments one joint at a time."""
    tone = spec.add_actuator(name="tone_FDPI", target=spec.actuator("FDPI").target)
    tone.trntype = mujoco.mjtTrn.mjTRN_TENDON
    tone.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    tone.gainprm = [0.0] + [0.0] * 9
    tone.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    tone.biasprm = [-TONE_N] + [0.0] * 9


# effects the library was not built for (block (d) of benchmarks/bench_diagnose.py): the right verdict is
# partial or ambiguous, never explained. Each is an edit of the truth's MJCF, or (the delay) of its input.
OUTSIDE_LIBRARY = {
    "50 ms input delay": None,
    "PIP-DIP coupling spring": lateral_band,
    "hand rolled 30 deg": rolled_hand,
    "FDPI tone, 1 N": flexor_tone,
}
INPUT_DELAY_S = 0.05


def edited(model_source: str | Path, edit) -> mujoco.MjModel:
    """The model of ``model_source`` (MJCF text, or the path of an MJCF file) compiled after ``edit(spec)``."""
    if isinstance(model_source, Path):
        spec = mujoco.MjSpec.from_file(str(model_source))
    else:
        spec = mujoco.MjSpec.from_string(model_source)
    edit(spec)
    return spec.compile()


def run_matrix_case(model: mujoco.MjModel, exotendons: list[str], hidden: list[EffectInstance], noise_deg: float,
             duration_s: float = 10.0, seeds=FIT_SEEDS, heldout_seed: int = HELDOUT_SEED,
             workers: int | None = None, noise_cutoff_hz: float | None = None, drift_deg: float = 0.0,
             input_delay_s: float = 0.0, input_design: str = "multisine", settle_s: float = 0.0,
             truth_model: mujoco.MjModel | None = None, noise_ar1_rho: float | None = None,
             noise_seeds: tuple[int, ...] | None = None) -> dict:
    """Synthesize fitting and held-out trials with ``hidden`` effects (and white, low-passed, AR(1) or
    drifting noise; multisine or staircase inputs; started at rest after ``settle_s``), diagnose, and score the result.
    ``truth_model``: the trials come from it (an MJCF edit the library has no effect for), the diagnosis
    works on ``model`` (and a ``poses`` input is planned on it, as an experimenter plans on the model they
    have). ``noise_seeds``: the fitting trials' noise drawn apart from their inputs (one per seed; equal
    ``seeds`` then repeat one input, as a rig repeats a motion)."""
    noise = dict(noise_deg=noise_deg, noise_cutoff_hz=noise_cutoff_hz, drift_deg=drift_deg, input_delay_s=input_delay_s,
                 input_design=input_design, settle_s=settle_s, noise_ar1_rho=noise_ar1_rho)
    source = model if truth_model is None else truth_model
    noise_of = noise_seeds or (None,) * len(seeds)
    fit = [synthesize(source, exotendons, duration_s, seed=s, effects=hidden, noise_seed=n, design_model=model, **noise)
           for s, n in zip(seeds, noise_of)]
    held = [synthesize(source, exotendons, duration_s, seed=heldout_seed, effects=hidden, design_model=model, **noise)]
    truth = synthesize(source, exotendons, duration_s, noise_deg=0.0, seed=heldout_seed, effects=hidden,
                       input_delay_s=input_delay_s, input_design=input_design, settle_s=settle_s, design_model=model)
    start = time.perf_counter()
    d = diagnose(model, exotendons, fit, held, workers=workers)
    wall = time.perf_counter() - start
    g0 = float(np.sqrt(np.mean(residuals(model, exotendons, [], [truth], d.outputs) ** 2)))
    g1 = float(np.sqrt(np.mean(residuals(model, exotendons, d.effects, [truth], d.outputs) ** 2)))
    named = {(e.name, e.location) for e in d.effects}
    wanted = {(e.name, e.location) for e in hidden}
    families = {(family_of(e.name), e.location) for e in d.effects}
    wanted_families = {(family_of(e.name), e.location) for e in hidden}
    errors = {}
    for h in hidden:
        match = [e for e in d.effects if (family_of(e.name), e.location) == (family_of(h.name), h.location)]
        errors[f"{h.name}@{h.location}"] = curve_error(match[0], h, model, truth) if match else float("nan")
    return {
        "hidden": [h.as_dict() for h in hidden], "named": [e.as_dict() for e in d.effects],
        "named_right": wanted <= named and (bool(wanted) or not named),
        "named_exactly": named == wanted,
        "family_right": wanted_families <= families and (bool(wanted_families) or not families),
        "forms": d.forms,
        "curve_error": errors, "gap_truth_before_rad": g0, "gap_truth_after_rad": g1,
        "gap_shrink": 1.0 - g1 / g0 if g0 > 0 else float("nan"),
        "runner_up": d.runner_up, "distinguishable": d.distinguishable, "wall_s": wall, "noise": d.noise,
        "verdict": verdict(d),
    }


def verdict(d) -> str:
    """The report's verdict (:func:`.verify.verdict_label`, the rule of ``fingerexo diagnose``'s report)
    from a diagnosis: each channel's error on the judged trials (held-out ones, or the fitting ones where
    the held-out trials do not exercise the gap) before and after the named effects."""
    return verdict_label(d.judged_rms_before, d.judged_rms_after, EXPLAINED_FACTOR * d.noise_sd_rad, d.effects,
                         d.distinguishable)


def passes(result: dict, noise_deg: float) -> bool:
    ok = result["named_right"] and result["gap_shrink"] >= GAP_SHRINK
    if noise_deg <= 0.2:
        ok = ok and all(e <= CURVE_TOLERANCE for e in result["curve_error"].values())
    return bool(ok)
