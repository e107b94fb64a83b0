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
    "rrr": "rehab_envs.plants.rrr:RRR",
}
CONTROLLERS = {
    "ct": "rehab_envs.controllers.computed_torque:ComputedTorque",
    "aan": "rehab_envs.controllers.aan:AANController",
    "region": "rehab_envs.controllers.region:RegionController",
}
TASKS = {
    "peng_circle": "rehab_envs.tasks.circle:PengCircle",
    "chen_window": "rehab_envs.tasks.spline:WindowCleaning",
    "chen_shoulder": "rehab_envs.tasks.spline:ClinicalShoulder",
    "chen_elbow": "rehab_envs.tasks.spline:ClinicalElbow",
    "chen_elbow_rotation": "rehab_envs.tasks.spline:ElbowShoulderRotation",
    "zhang_circle": "rehab_envs.tasks.zhang:ZhangCircle",
    "zhang_line": "rehab_envs.tasks.zhang:ZhangLine",
}
# env id (without the namespace) -> default constructor kwargs of AssistEnv
ENVS = {
    # RL episodes start on the path (the paper's centre start is for reproduction) and the
    # gain scales the whole CT force so that g = 0 is transparent, g = 1 Peng's controller.
    "FiveBarCT-v0": dict(plant="five_bar", controller="ct", task="peng_circle",
                         task_kwargs=dict(start="on_path"),
                         controller_kwargs=dict(scale_feedforward=True)),
    "UHPCT-v0": dict(plant="uhp", controller="ct", task="peng_circle",
                     task_kwargs=dict(radius_m=0.10, centre_m=(0.0, 0.0), start="on_path"),
                     controller_kwargs=dict(scale_feedforward=True)),
    "UHPAAN-v0": dict(plant="uhp", controller="aan", task="peng_circle",
                      task_kwargs=dict(radius_m=0.10, centre_m=(0.0, 0.0), start="on_path")),
    # k1 = 5e3 as for RRRRegion: keeps the sampled 1 kHz reference loop stable
    "UHPRegion-v0": dict(plant="uhp", controller="region", task="peng_circle",
                         task_kwargs=dict(radius_m=0.10, centre_m=(0.0, 0.0), start="on_path"),
                         controller_kwargs=dict(k1=5e3)),
    "NTUHArmAAN-v0": dict(plant="ntuh_arm", controller="aan", task="chen_window"),
    # Zhang & Cheah: the paper's circle leaves the RRR's reach (r = 0.25 m keeps it inside);
    # k1 = 5e3 (paper 5e4) keeps the sampled 1 kHz loop stable (α·max k_p·dt = 0.37, 3.7 at 5e4)
    "RRRRegion-v0": dict(plant="rrr", controller="region", task="zhang_circle",
                         task_kwargs=dict(radius_m=0.25), controller_kwargs=dict(k1=5e3)),
    "FiveBarRegion-v0": dict(plant="five_bar", controller="region", task="zhang_line",
                             controller_kwargs=dict(preset="experiment")),
}


def load(table: dict, name: str, what: str):
    """Import ``table[name]`` ("module:attr"); clear error for an unknown name."""
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; allowed: {sorted(table)}")
    mod, attr = table[name].split(":")
    return getattr(importlib.import_module(mod), attr)
