"""The figures of the real set-up, read from ``avis_setup.json`` (package data), and the
geometry that the model reads from them.

``avis_setup.json`` beside this module is ``shared/data/avis_setup.json`` of the project, byte
for byte (tests/test_avis.py compares them where the shared file is present): the installed
package carries the set-up's figures as the file that states them, not as a copy in code.
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np


def figures_from_json(d: dict) -> dict:
    """The figures the model uses, from the parsed ``avis_setup.json`` ``d``."""
    rb, iso, ctl = d["rigid_body"], d["isolator_modules"], d["experimental_controller"]
    J = rb["inertia_kgm2"]
    off = rb["module_offsets_m"]
    figures = {
        "sample_time_s": d["sample_time_s"],
        "mass_kg": rb["mass_kg"],
        "inertia_kgm2": (J["Jx"], J["Jy"], J["Jz"]),
        "module_offsets_m": (off["px"], off["py"], off["pz"]),
        "damping_Ns_per_m": iso["damping_Ns_per_m"],
        "stiffness_N_per_m": iso["stiffness_N_per_m"],
        "actuator_gains_tau": iso["actuator_gains_tau"],
        "K_act": d["K_act"]["matrix"],
        "K_act_polarity": d["K_act"]["polarity"],
        "K_sens": d["K_sens"]["matrix"],
        "K_sens_polarity": d["K_sens"]["polarity"],
        "K_sens_gain": d["K_sens"]["gain"],
        "sensor_filter_num": d["sensor_filter_F"]["num"],
        "sensor_filter_den": d["sensor_filter_F"]["den"],
        "translation_tf_num": ctl["translation_tf_z"]["num"],
        "rotation_tf_num": ctl["rotation_tf_z"]["num"],
        "controller_tf_den": ctl["translation_tf_z"]["den"],
    }
    return figures


FIGURES = figures_from_json(
    json.loads(resources.files(__package__).joinpath("avis_setup.json").read_text("utf-8"))
)

TS = float(FIGURES["sample_time_s"])
"""Sample time of the set-up, s (``sample_time_s``)."""

# Cartesian channel order of K_act's columns and K_sens's rows: x, y, z, rotations about x
# (phi), y, z. The paper's 2x2 subsystem is (z, phi).
CARTESIAN = ("x", "y", "z", "rx", "ry", "rz")
ZPHI = (2, 3)

# Module i sits at (sx px, sy py, -pz). The order is our reading of K_act: motors (1, 2) act at
# (+px, +py), (3, 4) at (+px, -py), (5, 6) at (-px, -py), (7, 8) at (-px, +py), and we take
# the isolator modules (rows of the stiffness table) in the same order.
MODULE_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
# Motor j: (module, direction) with direction 0, 1, 2 = x, y, z. Odd motors are vertical.
MOTORS = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 1), (2, 2), (3, 0), (3, 2))
# Geophone j: (module, direction); two per module on modules 1-3, as the paper says ("three
# out of four modules are equipped with two geophones each"). Read from inv(K_sens).
GEOPHONES = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 1), (2, 2))
