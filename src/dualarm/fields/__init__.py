"""Navigation functions: the shared log-space core and the dipolar field of Chapter 3."""

from dualarm.fields.logspace import (
    gradient_scale_log,
    log_denominator,
    navigation_value,
    navigation_value_direct,
)

__all__ = [
    "gradient_scale_log",
    "log_denominator",
    "navigation_value",
    "navigation_value_direct",
]
