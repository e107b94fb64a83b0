"""The one table of components and environment ids (string entry points, imported lazily).

Adding a plant or controller = one line here; ``rehab_envs/__init__.py`` registers every
row of :data:`ENVS` with Gymnasium as ``rehab_envs/<Id>``, and the tests are parametrised
over this table, so a new row is tested by the existing tests at once.
"""
from __future__ import annotations

import importlib

PLANTS = {
    "five_bar": "rehab_envs.plants.five_bar:FiveBar",
    "ntuh_arm": "rehab_envs.plants.ntuh_arm:NTUHArm",
    "uhp": "rehab_envs.plants.uhp:UHP",
}
CONTROLLERS = {
    "ct": "rehab_envs.controllers.computed_torque:ComputedTorque",
    "aan": "rehab_envs.controllers.aan:AANController",
}
TASKS = {
    "peng_circle": "rehab_envs.tasks.circle:PengCircle",
    "chen_window": "rehab_envs.tasks.spline:WindowCleaning",
    "chen_shoulder": "rehab_envs.tasks.spline:ClinicalShoulder",
    "chen_elbow": "rehab_envs.tasks.spline:ClinicalElbow",
    "chen_elbow_rotation": "rehab_envs.tasks.spline:ElbowShoulderRotation",
}
# env id (without the namespace) -> default constructor kwargs of AssistEnv
ENVS = {
    "FiveBarCT-v0": dict(plant="five_bar", controller="ct", task="peng_circle"),
    "UHPCT-v0": dict(plant="uhp", controller="ct", task="peng_circle",
                     task_kwargs=dict(radius_m=0.10, centre_m=(0.0, 0.0), start="on_path")),
    "UHPAAN-v0": dict(plant="uhp", controller="aan", task="peng_circle",
                      task_kwargs=dict(radius_m=0.10, centre_m=(0.0, 0.0), start="on_path")),
    "NTUHArmAAN-v0": dict(plant="ntuh_arm", controller="aan", task="chen_window"),
}


def load(table: dict, name: str, what: str):
    """Import ``table[name]`` ("module:attr"); clear error for an unknown name."""
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; allowed: {sorted(table)}")
    mod, attr = table[name].split(":")
    return getattr(importlib.import_module(mod), attr)
