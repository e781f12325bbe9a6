"""Errors that the command line turns into a one-line message and exit status 2."""


class ScenarioError(ValueError):
    """An invalid or infeasible scenario; the message names the field and what is allowed."""

    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")
