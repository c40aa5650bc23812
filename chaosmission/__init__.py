"""chaosmission: chaotic coverage patrol missions for drones.

The package is laid out by pipeline stage, each a subpackage that imports only from the stages
before it: ``core`` (shared values and helpers) -> ``field`` (the operator's file) ->
``planning`` (grid to safe chaotic path) -> ``mission`` (sorties, items, files) -> ``vehicle``
(link, pre-flight check, upload, flight) -> ``cli`` (options and printing).
"""

from chaosmission.core.errors import ChaosmissionError, FieldError, PlanningError, SafetyViolation
from chaosmission.field.reader import Field, load_field

__version__ = "0.3.0"

__all__ = [
    "ChaosmissionError",
    "Field",
    "FieldError",
    "PlanningError",
    "SafetyViolation",
    "load_field",
]
