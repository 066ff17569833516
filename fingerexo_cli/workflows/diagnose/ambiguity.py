"""When the data cannot tell a named effect from its runner-up: the alternatives, and what input would
tell them apart.

A diagnosis that closes the gap to the noise floor with effects it cannot tell from their runner-ups
(``distinguishable`` false: the runner-up within Z_DISTINCT noise SDs of the choice, held out) has not
named the missing effect: it has found one of several that fit. Its verdict is ``ambiguous``, not
``explained``; it lists each undecided choice with its rival, and says which trial would separate them,
from what each force depends on (its family's physics) and where it acts.
"""

from __future__ import annotations

from fingerexo_cli.model.effects import family_of

# what the force of each family depends on, in the terms a trial varies
DEPENDS_ON = {
    "nonlinear_passive_stiffness": "the joint angle (most near the range ends)",
    "joint_offset": "the joint angle",
    "interface_compliance": "the load the strap carries",
    "passive_muscle_scale": "the muscle's length (the joint angles it crosses, the wrist's included)",
    "sensor_offset": "nothing physical: only the reading",
    "joint_damping": "the joint's speed",
    "coulomb_friction": "the direction of motion, not its speed",
    "tendon_friction": "the cable's direction of sliding and its tension",
    "cable_slack": "the cable's tension (low tension only)",
    "actuator_inertia": "the joint's acceleration",
    "segment_mass": "the acceleration and the posture (gravity)",
}
CABLE = ("tendon_friction", "cable_slack")     # families a load cell on the cable tells apart


def alternatives(steps: list[dict]) -> list[dict]:
    """Every choice of the diagnosis that its runner-up was not told from: ``{"named", "alternative",
    "z_behind", "to_tell_apart"}`` (named and alternative as ``name@location``)."""
    out = []
    for step in steps:
        rival = step.get("runner_up")
        if not rival or step.get("distinguishable", True):
            continue
        chosen = step.get("best") or (step.get("tried") or [{}])[0].get("effect")
        if not chosen:
            continue
        out.append({"named": f"{chosen['name']}@{chosen['location']}",
                    "alternative": f"{rival['name']}@{rival['location']}",
                    "z_behind": float(rival.get("z_behind", float("nan"))),
                    "to_tell_apart": to_tell_apart(chosen, rival)})
    return out


def to_tell_apart(a: dict, b: dict) -> str:
    """The input that separates effect ``a`` from ``b`` (each ``{"name", "location"}``)."""
    fa, fb = family_of(a["name"]), family_of(b["name"])
    da, db = DEPENDS_ON.get(fa, "its own variable"), DEPENDS_ON.get(fb, "its own variable")
    if a["location"] != b["location"]:
        where = (f"moves {a['location']} while {b['location']} is still, and the reverse"
                 f"{' (or measures the cable tension at the finger)' if fa in CABLE or fb in CABLE else ''}")
        return f"a trial that {where}: {fa} acts at {a['location']}, {fb} at {b['location']}"
    if da != db:
        return (f"the motion repeated at another speed and amplitude: {fa}'s force depends on {da}, {fb}'s on {db}")
    return f"a trial over more of {a['location']}'s range, at more than one speed: both depend on {da}"

