"""Navigation functions: the shared log-space core, the dipolar field of Chapter 3 (`dipolar`)
and the connectivity-constrained finger fields of Chapter 5 (`holonomic`)."""

from dualarm.fields.logspace import (
    gradient_scale_log,
    log_denominator,
    navigation_value,
)

__all__ = [
    "gradient_scale_log",
    "log_denominator",
    "navigation_value",
]
