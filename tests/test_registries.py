"""Every registered entry obeys its registry's contract (the pattern of dm_control's suite_test.py): one
test per entry and invariant, so a new pathology, effect, controller, experiment or config is checked
the moment it is registered or shipped, with nothing to add here unless it needs parameters.

* pathologies (:data:`fingerexo_cli.config.pathology.PATHOLOGIES`): applied to the healthy trial, the
  result validates, differs from the input, leaves the input untouched and is reproducible;
* effects (:data:`fingerexo_cli.model.effects.LIBRARY`): installed on the finger model, a 0.2 s passive
  replay (201 physics steps) stays finite, is bitwise reproducible and differs from the nominal replay;
* device controllers (:data:`fingerexo_cli.control.CONTROLLERS`): on a fixed sensor sequence, finite
  tensions, one per exotendon, within [min_tension_N, max_tension_N], identical after ``reset()``;
* shipped experiments and ``configs/*.yaml``: each loads and validates without running; a YAML no
  loader covers fails here.

The physics of each effect is tested in tests/model/test_effects.py; this file only checks the
registry-wide invariants.
"""

from __future__ import annotations

import copy
import inspect
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from fingerexo_cli.batch.plan import check_trial_against_model, read_trial_dict, trial_from_dict
from fingerexo_cli.config.pathology import PATHOLOGIES, apply_pathologies
from fingerexo_cli.control import CONTROLLERS, SensorReadings
from fingerexo_cli.model.build import load_model
from fingerexo_cli.model.effects import LIBRARY, EffectInstance, curve_of, make_plan
from fingerexo_cli.workflows.diagnose.replay import replay_measured as replay
from fingerexo_cli.workflows.experiments import list_experiments
from tests.conftest import CONFIGS, MODELS, SHARED

EXO = ["TFD", "TFP", "TE"]
FINGER_JOINTS = ["mcp", "pip", "dip"]


# --- pathologies ------------------------------------------------------------------------------------

# The paper's values (the table in fingerexo_cli/config/pathology.py); a pathology not listed is applied
# with its defaults, and fails below if it has required parameters.
PATHOLOGY_PARAMS = {
    "weak_muscle_strength": {"muscle": "FDSI", "factor": 0.5},
    "weak_muscle_excitation": {"muscle": "FDSI", "max": 0.05},
    "hypertonicity": {"factor": 2.0},
    "imbalance": {"min": 0.8, "max": 1.0, "muscles": ["FDSI", "FDPI"]},
    "contracture": {"muscle": "FDSI", "factor": 0.9},
    "recovery": {"level": 0.15},
}
HEALTHY = CONFIGS / "healthy.yaml"


@pytest.fixture(scope="module")
def healthy_dict():
    return read_trial_dict(HEALTHY, ["trajectory.duration_s=0.3"])


def _edit(name):
    return [{"name": name, **copy.deepcopy(PATHOLOGY_PARAMS.get(name, {}))}]


def _spec_dump(data):
    return trial_from_dict(data, f"{HEALTHY} (edited)", HEALTHY.parent).model_dump(mode="json")


def test_every_pathology_has_chosen_parameters():
    """PATHOLOGY_PARAMS names only registered pathologies (a renamed one would silently get defaults)."""
    stale = sorted(set(PATHOLOGY_PARAMS) - set(PATHOLOGIES))
    assert not stale, f"expected PATHOLOGY_PARAMS to name only registered pathologies; not registered: {stale}"


@pytest.mark.parametrize("name", sorted(PATHOLOGIES), ids=sorted(PATHOLOGIES))
def test_pathology_validates_changes_the_trial_and_leaves_the_input_alone(name, healthy_dict):
    before = copy.deepcopy(healthy_dict)
    result = apply_pathologies(healthy_dict, _edit(name), source=f"pathology {name}")
    assert healthy_dict == before, f"expected apply_pathologies to leave the input mapping unchanged ({name})"
    edited = result.trial
    assert edited != healthy_dict, f"expected {name} with {PATHOLOGY_PARAMS.get(name, {})} to change the trial mapping"
    spec = trial_from_dict(edited, f"{HEALTHY} ({name})", HEALTHY.parent)
    check_trial_against_model(spec, f"{HEALTHY} ({name})")
    assert spec.model_dump(mode="json") != _spec_dump(healthy_dict), (
        f"expected the validated TrialSpec after {name} to differ from the healthy one (the edit sets a field "
        "the spec keeps)")
    bounds = edited.get("excitation_bounds", {})
    unset = [b for b in result.bounded if b not in bounds]
    assert not unset, f"expected every actuator {name} reports as bounded to have excitation bounds; missing: {unset}"
    for actuator in result.bounded:
        lo, hi = bounds[actuator]
        assert 0.0 <= lo <= hi <= 1.0, f"expected {name}'s bound on {actuator} within 0 <= lo <= hi <= 1, got {lo, hi}"


@pytest.mark.parametrize("name", sorted(PATHOLOGIES), ids=sorted(PATHOLOGIES))
def test_pathology_is_deterministic(name, healthy_dict):
    first = apply_pathologies(healthy_dict, _edit(name), source=name)
    second = apply_pathologies(healthy_dict, _edit(name), source=name)
    assert first.trial == second.trial, f"expected {name} applied twice to the same trial to give equal mappings"
    assert first.bounded == second.bounded, f"expected {name} applied twice to report the same bounded actuators"


@pytest.mark.parametrize("name", sorted(PATHOLOGIES), ids=sorted(PATHOLOGIES))
def test_pathology_function_called_directly_returns_a_new_mapping(name, healthy_dict):
    trial = copy.deepcopy(healthy_dict)
    params = copy.deepcopy(PATHOLOGY_PARAMS.get(name, {}))
    result = PATHOLOGIES[name](trial, **params)
    assert trial == healthy_dict and result.trial is not trial, (
        f"expected PATHOLOGIES[{name!r}](trial) to return a new mapping and leave its argument unchanged")


# --- effects ----------------------------------------------------------------------------------------

# Where and how strongly each effect is installed: a location of its kind and a physically plausible
# magnitude inside the parameter bounds (the larger magnitudes of the identification matrix,
# tests/support/matrix.py). "rocking" is the rig whose exoskeleton links rock on strap hinges: the
# default finger model has no exoskeleton joints, so interface compliance has no location on it. An
# effect not listed goes at its first location with its typical parameters.
EFFECT_SETTINGS = {
    "nonlinear_passive_stiffness": ("finger", "pip", {"k_ext_Nm": 0.015, "k_flex_Nm": 0.015, "width_rad": 0.3}),
    "joint_damping": ("finger", "mcp", {"c_Nms": 3e-3, "exponent": 0.5}),      # power law: the per-step path
    "coulomb_friction": ("finger", "dip", {"f_Nm": 1.5e-3}),
    "tendon_friction": ("finger", "TFP", {"mu": 0.3}),
    "actuator_inertia": ("finger", "mcp", {"inertia_kgm2": 1.5e-4}),
    "interface_compliance": ("rocking", "exo_mid", {"k_Nm_per_rad": 0.03}),
    "joint_offset": ("finger", "pip", {"delta_rad": 0.15}),
    "segment_mass": ("finger", "midph", {"scale": 4.0}),
    "sensor_offset": ("finger", "mcp", {"offset_rad": 0.08}),
    "cable_slack": ("finger", "TFP", {"slack_N": 0.5}),       # TE pulls only 0.1-0.3 N in the first 0.2 s
    "passive_muscle_scale": ("finger", "FDPI", {"scale": 4.0}),
}
REPLAY_S = 0.2          # 201 steps of 1 ms
MIN_EFFECT_RAD = 1e-4   # an effect that moves no output by this much over the replay does nothing


@pytest.fixture(scope="module")
def rigs():
    from fingerexo_cli.model import anatomy
    from fingerexo_cli.model.generate import exo_model_text
    from fingerexo_cli.workflows.diagnose.synth import synthesize

    models = {"finger": load_model(MODELS / "finger_exo.xml"),
              "rocking": mujoco.MjModel.from_xml_string(exo_model_text(anatomy.Design(topology="rocking")))}
    out = {}
    for key, model in models.items():
        trial = synthesize(model, EXO, duration_s=REPLAY_S, seed=3)
        out[key] = (model, trial, replay(model, trial, EXO))
    return out


def _placement(name, rigs):
    if name in EFFECT_SETTINGS:
        rig, location, params = EFFECT_SETTINGS[name]
        return rig, EffectInstance(name, location, dict(params))
    for rig, (model, _, _) in rigs.items():
        locations = LIBRARY[name].locations(model, EXO)
        if locations:
            return rig, EffectInstance(name, locations[0], {})
    pytest.fail(f"expected effect {name} to have a location on the finger or the rocking rig; it has none")


def _outputs(run):
    return {f"{kind}_{j}": values for kind, series in (("q", run.angle_rad), ("v", run.velocity_rad_s))
            for j, values in series.items()}


def _assert_bitwise_equal(a, b, what):
    a, b = _outputs(a), _outputs(b)
    assert a.keys() == b.keys(), f"expected {what} to give the same output channels, got {sorted(a)} vs {sorted(b)}"
    unequal = [k for k in a if not np.array_equal(a[k], b[k])]
    assert not unequal, f"expected {what} to be bitwise equal; channels that differ: {unequal}"


@pytest.mark.parametrize("name", sorted(LIBRARY), ids=sorted(LIBRARY))
def test_effect_placement_is_one_of_its_locations_within_bounds(name, rigs):
    rig, inst = _placement(name, rigs)
    effect = LIBRARY[name]
    allowed = effect.locations(rigs[rig][0], EXO)
    assert inst.location in allowed, f"expected {name}'s location {inst.location!r} among its locations {allowed} on {rig}"
    unknown = sorted(set(inst.parameters) - {p.name for p in effect.params})
    assert not unknown, f"expected {name}'s chosen parameters to be parameters of the effect; unknown: {unknown}"
    for p in effect.params:
        value = inst.parameters.get(p.name, p.typical)
        assert p.lo <= value <= p.hi, f"expected {name}.{p.name} = {value} within [{p.lo}, {p.hi}] {p.unit}"


@pytest.mark.parametrize("name", sorted(LIBRARY), ids=sorted(LIBRARY))
def test_effect_replay_is_finite_reproducible_and_does_something(name, rigs):
    rig, inst = _placement(name, rigs)
    model, trial, nominal = rigs[rig]
    first = replay(make_plan(model, EXO, [inst]), trial, EXO)
    for channel, values in _outputs(first).items():
        assert np.all(np.isfinite(values)), f"expected a finite {REPLAY_S} s replay with {inst}; {channel} is not"
    second = replay(make_plan(model, EXO, [inst]), trial, EXO)
    _assert_bitwise_equal(first, second, f"two replays with {inst} on fresh plans")
    moved = max(float(np.max(np.abs(first.angle_rad[j] - nominal.angle_rad[j]))) for j in nominal.angle_rad)
    assert moved > MIN_EFFECT_RAD, (f"expected {inst} to move some output by more than {MIN_EFFECT_RAD} rad "
                                    f"against the nominal replay, moved {moved:.3g} rad")
    _assert_bitwise_equal(replay(model, trial, EXO), nominal,
                          f"the nominal replay after installing {name} and the one before (make_plan copies the model)")


@pytest.mark.parametrize("name", sorted(LIBRARY), ids=sorted(LIBRARY))
def test_effect_plan_replays_the_same_twice(name, rigs):
    """identify.residuals replays one plan over several trials: each replay must not depend on the last."""
    rig, inst = _placement(name, rigs)
    model, trial, _ = rigs[rig]
    plan = make_plan(model, EXO, [inst])
    _assert_bitwise_equal(replay(plan, trial, EXO), replay(plan, trial, EXO), f"two replays of one plan with {inst}")


@pytest.mark.parametrize("name", sorted(LIBRARY), ids=sorted(LIBRARY))
def test_effect_curve_is_finite_and_not_zero(name, rigs):
    rig, inst = _placement(name, rigs)
    model, trial, nominal = rigs[rig]
    dt = float(np.median(np.diff(trial.time_s)))
    visited = {f"T_{e}": t for e, t in trial.tension_N.items()}
    for j, q in nominal.angle_rad.items():
        visited[f"q_{j}"] = q
        visited[f"v_{j}"] = nominal.velocity_rad_s[j]
        visited[f"a_{j}"] = np.gradient(nominal.velocity_rad_s[j], dt)
    curve = np.asarray(curve_of(inst, model, visited))
    assert curve.size and np.all(np.isfinite(curve)), f"expected a finite, non-empty characteristic curve of {inst}"
    assert np.any(curve != 0), f"expected {inst}'s characteristic curve to be non-zero somewhere on the visited range"


# --- device controllers ---------------------------------------------------------------------------

# Simple gains per controller (its defaults otherwise); the torque controller's default commands nothing.
CONTROLLER_GAINS = {"torque": {"torque_Nm": (0.02, 0.01, 0.005)}}
N_UPDATES, DT = 60, 0.01


# moment_arm_m: tests/conftest.py


def _readings():
    """A fixed sensor sequence: the finger lags a 1 Hz reference, the cables read about 1-2 N."""
    out = []
    for k in range(N_UPDATES):
        t = k * DT
        ref = np.array([0.5, 0.6, 0.4]) * (1 - np.cos(2 * np.pi * t))
        ref_v = np.array([0.5, 0.6, 0.4]) * 2 * np.pi * np.sin(2 * np.pi * t)
        angle = 0.8 * ref + np.array([0.02, -0.01, 0.03]) * np.sin(7 * t)
        out.append(SensorReadings(t, angle, 0.8 * ref_v, 1.5 + 0.5 * np.sin(np.arange(3) + 3 * t), ref, ref_v))
    return out


def _make(name, arms):
    device = CONTROLLERS[name](**CONTROLLER_GAINS.get(name, {}))
    device.moment_arm_m = arms.copy()
    return device


def _run(device):
    return np.array([device.tensions(s, DT) for s in _readings()])


def test_controller_gains_name_registered_controllers():
    stale = sorted(set(CONTROLLER_GAINS) - set(CONTROLLERS))
    assert not stale, f"expected CONTROLLER_GAINS to name only registered controllers; not registered: {stale}"


@pytest.mark.parametrize("name", sorted(CONTROLLERS), ids=sorted(CONTROLLERS))
def test_controller_tensions_are_finite_one_per_cable_and_within_limits(name, moment_arm_m):
    device = _make(name, moment_arm_m)
    assert device.name == name, f"expected CONTROLLERS[{name!r}].name == {name!r}, got {device.name!r}"
    assert 0.0 <= device.min_tension_N <= device.max_tension_N, (
        f"expected 0 <= min_tension_N <= max_tension_N for {name}, got {device.min_tension_N}, {device.max_tension_N}")
    tensions = _run(device)
    assert tensions.shape == (N_UPDATES, len(EXO)), (
        f"expected {name} to return one tension per exotendon ({len(EXO)}), got shape {tensions.shape[1:]}")
    assert np.all(np.isfinite(tensions)), f"expected finite tensions from {name}"
    assert tensions.min() >= device.min_tension_N and tensions.max() <= device.max_tension_N, (
        f"expected {name}'s tensions within [{device.min_tension_N}, {device.max_tension_N}] N (cables only pull), "
        f"got [{tensions.min():.4g}, {tensions.max():.4g}]")
    assert np.ptp(tensions) > 0, f"expected {name}'s tensions to respond to the changing sensor readings"


@pytest.mark.parametrize("name", sorted(CONTROLLERS), ids=sorted(CONTROLLERS))
def test_controller_is_deterministic_after_reset(name, moment_arm_m):
    device = _make(name, moment_arm_m)
    device.reset()                  # the loop resets before the first update
    first = _run(device)
    device.reset()
    again = _run(device)
    assert np.array_equal(first, again), f"expected {name} to repeat its tensions bitwise after reset()"
    fresh = _make(name, moment_arm_m)
    fresh.reset()
    assert np.array_equal(first, _run(fresh)), f"expected a new {name} to give the same tensions as a reset one"


@pytest.mark.parametrize("name", sorted(CONTROLLERS), ids=sorted(CONTROLLERS))
def test_controller_works_for_any_number_of_joints_after_reset(name, moment_arm_m):
    """A device on two joints (a thumb, a two-link rig): reset() must not assume the finger's three."""
    gains = {k: tuple(v)[:2] if isinstance(v, tuple) else v for k, v in CONTROLLER_GAINS.get(name, {}).items()}
    device = CONTROLLERS[name](**gains)         # per-joint gains (torque_Nm) given for the two joints
    device.moment_arm_m = moment_arm_m[:2].copy()
    device.reset()
    readings = [SensorReadings(s.time_s, s.angle_rad[:2], s.velocity_rad_s[:2], s.tension_N, s.ref_angle_rad[:2],
                               s.ref_velocity_rad_s[:2]) for s in _readings()]
    tensions = np.array([device.tensions(s, DT) for s in readings])
    assert tensions.shape == (N_UPDATES, len(EXO)) and np.all(np.isfinite(tensions)), (
        f"expected {name} on two joints to give finite tensions, one per cable, got shape {tensions.shape}")


# --- shipped experiments ------------------------------------------------------------------------------

EXPERIMENTS = list_experiments()


def test_experiments_are_the_files_in_configs_experiments():
    files = sorted(p.stem for p in (CONFIGS / "experiments").glob("*.yaml"))
    assert EXPERIMENTS == files, f"expected list_experiments() to list configs/experiments/*.yaml {files}, got {EXPERIMENTS}"


@pytest.mark.parametrize("name", EXPERIMENTS, ids=EXPERIMENTS)
def test_experiment_loads_and_every_variant_validates(name):
    """What run_experiment checks before it runs: the spec, the baseline, each variant's edits and trial."""
    from fingerexo_cli.config.base import apply_overrides
    from fingerexo_cli.config.experiment import load_experiment
    from fingerexo_cli.workflows.experiments import experiment_path

    path = experiment_path(name)
    spec = load_experiment(path)
    assert spec.variants, f"expected experiment {name} to have at least one variant"
    base = read_trial_dict((path.parent / spec.trial).resolve())
    healthy = trial_from_dict(base, f"{path}: healthy", path.parent)
    check_trial_against_model(healthy, f"{path}: healthy")
    for variant_name, variant in spec.variants.items():
        source = f"{path}: variants.{variant_name}"
        edited = apply_pathologies(base, variant.pathology, source=source).trial
        edited = apply_overrides(edited, [f"{k}={v}" for k, v in variant.set.items()])
        trial = trial_from_dict(edited, source, path.parent)
        check_trial_against_model(trial, source)
        assert trial.model_dump(mode="json") != healthy.model_dump(mode="json"), (
            f"expected variant {variant_name} of {name} to differ from the healthy baseline")


# --- shipped configs ------------------------------------------------------------------------------

def _load_trial(path):
    from fingerexo_cli.batch.plan import load_trial

    spec = load_trial(path)
    check_trial_against_model(spec, str(path))       # as `fingerexo validate` does


def _load_study(path):
    from fingerexo_cli.batch.plan import load_study

    plan = load_study(path)
    assert plan.cases and len(plan.trials) == len(plan.cases), (
        f"expected {path.name} to expand to at least one case with one validated trial each, got "
        f"{len(plan.cases)} cases, {len(plan.trials)} trials")


def _load_optimisation(path):
    from fingerexo_cli.workflows.optimise import load_optimization

    plan = load_optimization(path)
    assert plan.spec.variables, f"expected {path.name} to have optimisation variables"


def _load_calibration(path):
    """`fingerexo calibrate`: the optimisation loader, then the topology of the (generated) model."""
    from fingerexo_cli.config.base import resolve_paths
    from fingerexo_cli.model.calibration import model_topology
    from fingerexo_cli.workflows.optimise import load_optimization

    plan = load_optimization(path)
    assert all(v.startswith("design.") for v in plan.spec.variables), (
        f"expected a calibration ({path.name}) to vary design.* fields only, got {list(plan.spec.variables)}")
    model_topology(resolve_paths(plan.base_trial, plan.path.parent)["model"])


def _load_sensitivity(path):
    from fingerexo_cli.workflows.sensitivity import load_sensitivity

    plan = load_sensitivity(path)
    n = len(plan.spec.parameters)
    assert plan.points.shape == (plan.spec.trajectories * (n + 1), n), (
        f"expected {path.name} to draw trajectories x (D + 1) Morris points of D = {n}, got {plan.points.shape}")


def _load_fit(path):
    from fingerexo_cli.config.fit import load_fit_config
    from fingerexo_cli.workflows.fidelity.data import check_against_model, read_csv

    cfg = load_fit_config(path)
    assert cfg.model.is_file(), f"expected the model of {path.name} to exist: {cfg.model}"
    model = load_model(cfg.model)
    for entry in cfg.data:
        assert entry.path.is_file(), f"expected the data file of {path.name} to exist: {entry.path}"
        check_against_model(read_csv(entry.path), model, str(cfg.model))
    actuators = {model.actuator(i).name for i in range(model.nu)}
    unknown = sorted(set(cfg.muscles) - actuators)
    assert not unknown, f"expected the muscles of {path.name} to be actuators of {cfg.model.name}; unknown: {unknown}"


def _load_ensemble(path):
    from fingerexo_cli.workflows.ensemble import load_ensemble

    load_ensemble(path)


LOADERS = {"trial": _load_trial, "study": _load_study, "optimisation": _load_optimisation,
           "calibration": _load_calibration, "sensitivity": _load_sensitivity, "fit": _load_fit,
           "ensemble": _load_ensemble}

# Which loader each shipped configs/*.yaml goes through (the command that reads it). A new YAML must be
# added here: the test below fails for a file no loader covers.
CONFIG_KINDS = {
    "arm26.yaml": "trial",                       # fingerexo run / compare-opensim
    "healthy.yaml": "trial",
    "high_stiffness.yaml": "trial",
    "low_stiffness.yaml": "trial",
    "smoke.yaml": "study",                       # fingerexo sweep
    "stiffness.yaml": "study",
    "stiffness_chosen.yaml": "study",
    "stiffness_slice.yaml": "study",
    "optimize_stiffness.yaml": "optimisation",   # fingerexo optimize
    "calibrate_paper.yaml": "calibration",       # fingerexo calibrate
    "calibrate_paper_rocking.yaml": "calibration",
    "calibrate_plausible.yaml": "calibration",
    "ensemble_plausible.yaml": "ensemble",          # fingerexo ensemble
    "calibrate_plausible_pretension.yaml": "calibration",
    "ensemble_plausible_pretension.yaml": "ensemble",
    "calibrate_plausible_rocking.yaml": "calibration",
    "ensemble_plausible_rocking.yaml": "ensemble",
    "sensitivity.yaml": "sensitivity",           # fingerexo sensitivity
    "moment_arms.yaml": "fit",                   # fingerexo fit-moment-arms
}
SHIPPED = sorted(p.name for p in CONFIGS.glob("*.yaml"))


def _missing_shared_files(path: Path) -> list[str]:
    """Files under ../shared/ the YAML names (any string value pointing there) that are absent."""
    def strings(node):
        if isinstance(node, dict):
            for value in node.values():
                yield from strings(value)
        elif isinstance(node, list):
            for value in node:
                yield from strings(value)
        elif isinstance(node, str):
            yield node

    shared = SHARED.resolve()
    missing = []
    for text in strings(yaml.safe_load(path.read_text()) or {}):
        if "shared/" not in text:
            continue
        target = (path.parent / text).resolve()
        if (target == shared or shared in target.parents) and not target.exists():
            missing.append(text)
    return missing


def test_config_table_names_only_shipped_files():
    stale = sorted(set(CONFIG_KINDS) - set(SHIPPED))
    assert not stale, f"expected CONFIG_KINDS to name only files in configs/; not there: {stale}"
    unknown = sorted({k for k in CONFIG_KINDS.values()} - set(LOADERS))
    assert not unknown, f"expected every kind in CONFIG_KINDS to have a loader; no loader for: {unknown}"


@pytest.mark.parametrize("name", SHIPPED, ids=SHIPPED)
def test_shipped_config_loads_and_validates(name):
    kind = CONFIG_KINDS.get(name)
    assert kind in LOADERS, (f"expected configs/{name} to be covered by a loader: add it to CONFIG_KINDS in "
                             f"{Path(__file__).name} as one of {sorted(LOADERS)}")
    path = CONFIGS / name
    missing = _missing_shared_files(path)
    if missing:
        pytest.skip(f"configs/{name} needs {', '.join(missing)}, absent: ../shared/ is not beside the checkout")
    LOADERS[kind](path)


def test_loaders_match_the_clis_dispatch():
    """`fingerexo validate` calls a YAML with a 'trial' or 'sweep' key a study, anything else a trial: the
    trial and study entries of CONFIG_KINDS must agree (the other kinds have their own commands)."""
    from fingerexo_cli.config.base import read_yaml
    from fingerexo_cli.config.study import is_study_dict

    wrong = [(n, k) for n, k in CONFIG_KINDS.items() if k in ("trial", "study") and n in SHIPPED
             and is_study_dict(read_yaml(CONFIGS / n)) != (k == "study")]
    assert not wrong, f"expected the trial/study kinds of CONFIG_KINDS to match is_study_dict; they do not for {wrong}"


def test_signatures_accept_the_chosen_parameters():
    """PATHOLOGY_PARAMS and CONTROLLER_GAINS use parameter names the registered callables accept."""
    bad = []
    for name, params in PATHOLOGY_PARAMS.items():
        if name in PATHOLOGIES:
            try:
                inspect.signature(PATHOLOGIES[name]).bind({}, **params)
            except TypeError as exc:
                bad.append(f"pathology {name}: {exc}")
    for name, gains in CONTROLLER_GAINS.items():
        if name in CONTROLLERS:
            try:
                CONTROLLERS[name](**gains)
            except TypeError as exc:
                bad.append(f"controller {name}: {exc}")
    assert not bad, f"expected the chosen parameters to fit the signatures: {bad}"
