"""Part mechanics (pure Python, no ROS): part description, radius and push functions, pushing with friction,
tilts. See docs/mechanics.md for the derivations and /tmp/team/MECHANICS_API.md for the contract.

``stop_push_check`` here is tilt.py's (omega/v signature, returns a PushCheck); it delegates to
``stop_push.stop_push_check`` (fence-angle / omega / belt-speed signature), which is reached as
``mechanics.stop_push.stop_push_check``. Every other public name of stop_push.py is exported here."""
from .angles import ANGLE_TOL, TWO_PI, angle_diff, wrap_to_2pi, wrap_to_pi
from .part import (REL_TOL, Part, PartError, convex_hull, load_part, part_from_dict, part_from_msg,
                   part_from_vertices, part_to_dict)
from .pressure import LinearPressure, PressureError, linear_pressure, support_pressure
from .push import PushFunction, PushStep, push_function
from .symmetry import SYMMETRY_REL_TOL, SYMMETRY_TOL, symmetry_tolerance
from .friction import (CatchResult, FrictionError, PushCheck, catch, contact_direction, min_contact_radii,
                       min_contact_radius, push_check, push_is_stable, push_is_stable_over, rotation_center)
from .radius import (METASTABLE_REL_TOL, Edge, edge_for_direction, metastable_edges, radius,
                     radius_derivative, radius_extrema, radius_structure, resting_edges, stable_edges)
from . import stop_push
from .stop_push import *  # noqa: F401,F403  (its __all__; the tilt import below keeps tilt's stop_push_check)
from .tilt import (StopContact, TiltError, balance_position, edge_coordinates, stop_contact, stop_contact_radius,
                   stop_push_check, stop_push_feasible, tilt_limit, tilt_limits)

__all__ = [
    "CatchResult", "FrictionError", "PushCheck", "catch", "contact_direction", "min_contact_radii",
    "min_contact_radius", "push_check", "push_is_stable", "push_is_stable_over", "rotation_center",
    "StopContact", "TiltError", "balance_position", "edge_coordinates", "stop_contact", "stop_contact_radius",
    "stop_push_check", "stop_push_feasible", "tilt_limit", "tilt_limits",
    "ANGLE_TOL", "Edge", "METASTABLE_REL_TOL", "Part", "PartError", "PushFunction", "PushStep",
    "REL_TOL", "TWO_PI", "angle_diff", "convex_hull", "edge_for_direction", "load_part", "metastable_edges",
    "part_from_dict", "part_from_msg", "part_from_vertices", "part_to_dict", "push_function", "radius",
    "radius_derivative", "radius_extrema", "radius_structure", "resting_edges", "stable_edges", "wrap_to_2pi",
    "wrap_to_pi",
    "LinearPressure", "PressureError", "linear_pressure", "support_pressure",
    "stop_push", "SYMMETRY_REL_TOL", "SYMMETRY_TOL", "symmetry_tolerance",
]
__all__ += [_n for _n in stop_push.__all__ if _n not in __all__]
