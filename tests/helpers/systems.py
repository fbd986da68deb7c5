"""Small systems as system-file dicts, shared by tests of several layers."""
from __future__ import annotations

SOURCE_INTO_MASSES = {
    "experiment": {"step": 0.01, "stop_time": 1.0},
    "components": {
        "ref": {"model": "joint_reference_3", "parameters": {"profile": "step", "q1": [1.0, 2.0, 3.0]}},
        "plant": {"model": "mass_spring_damper_3"},
    },
    "connections": {
        "ref.q_ref[1]": {"to": "plant.tau[1]", "factor": 2.0, "offset": 0.5},
        "ref.q_ref[2]": "plant.tau[2]",
    },
}
