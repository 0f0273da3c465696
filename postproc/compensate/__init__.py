"""Geometric-error model and per-pose compensation (the compensate stage).

* :func:`load_error_map` reads and validates an error map for a machine;
* :func:`actual_tool_pose` is the forward kinematics of the erroneous machine;
* :func:`compensate_joints` corrects a JointPath so that the erroneous machine reaches the
  CL poses (optimizers ``newton`` (default), ``qhga``, ``ga``, ``pso``).

See docs/error-map.md (file format, semantics) and docs/compensation.md (optimizers).
"""

from __future__ import annotations

import importlib

# where each name lives: imported on first use, so that a run without an error map (and
# the command line's start) does not load the compensation modules
_HOMES = {
    "OPTIMIZERS": "compensate",
    "CompensationReport": "compensate",
    "compensate_joints": "compensate",
    "residual_errors": "compensate",
    "solve_poses": "compensate",
    "ComponentTable": "errormap",
    "ErrorMap": "errormap",
    "empty_map": "errormap",
    "format_error_map": "mapfile",
    "load_error_map": "mapfile",
    "parse_error_map": "mapfile",
    "ErroneousMachine": "model",
    "actual_tool_pose": "model",
    "machine_error_names": "names",
    "required_count": "names",
    "measured_map": "synth",
    "synthetic_map": "synth",
}

__all__ = [
    "OPTIMIZERS",
    "CompensationReport",
    "ComponentTable",
    "ErroneousMachine",
    "ErrorMap",
    "actual_tool_pose",
    "compensate_joints",
    "empty_map",
    "format_error_map",
    "load_error_map",
    "machine_error_names",
    "measured_map",
    "parse_error_map",
    "required_count",
    "residual_errors",
    "solve_poses",
    "synthetic_map",
]


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
