"""chaosmission: chaotic coverage patrol missions for drones."""

from chaosmission.core.errors import ChaosmissionError, FieldError, PlanningError, SafetyViolation
from chaosmission.field.reader import Field, load_field

__all__ = [
    "ChaosmissionError",
    "Field",
    "FieldError",
    "PlanningError",
    "SafetyViolation",
    "load_field",
]
