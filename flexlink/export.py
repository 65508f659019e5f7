"""``flexlink export``: the complete MJCF of an experiment's rig, and a note of what it leaves out.

Motors are native MuJoCo actuators and go into the file. The other actuator kinds (joint forces,
piezo patches' bending-moment pairs, exciters) act from Python through ``qfrc_applied`` at each
sample instant, so stock MuJoCo loading the file does not see them: an XML comment at the top of
the file lists them with their configuration.
"""

from __future__ import annotations


def python_actuators(exp) -> dict[str, object]:
    """Actuators with no MuJoCo actuator of their own (none named ``<name>_...`` in the model)."""
    model = exp.rig.model
    native = [model.actuator(i).name for i in range(model.nu)]
    return {name: act for name, act in exp.actuators.items()
            if not any(a.startswith(f"{name}_") for a in native)}


def mjcf(exp) -> str:
    """The rig's MJCF, with a comment after the root element naming the actuators it omits."""
    xml = exp.rig.to_xml()
    omitted = python_actuators(exp)
    if not omitted:
        return xml
    lines = ["flexlink applies these actuators from Python (qfrc_applied at each sample instant);",
             "they are not in this file, so stock MuJoCo runs this model without them:"]
    for name, act in omitted.items():
        keys = act.config.model_dump(exclude_defaults=True, exclude={"kind"})
        settings = ", ".join(f"{k} = {v}" for k, v in keys.items())
        lines.append(f"  {name}: {act.config.kind} ({settings})")
    comment = "  <!--\n" + "\n".join(f"    {line}".replace("--", "- -") for line in lines) + "\n  -->\n"
    head, _, rest = xml.partition("\n")
    return f"{head}\n{comment}{rest}"
