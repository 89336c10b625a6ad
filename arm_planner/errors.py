"""Exceptions of the planner, each a ValueError so callers catch a user's mistake as one kind."""


class ScenarioError(ValueError):
    """A scenario file is invalid; the message names the file, the key path and the expectation."""


class PathError(ValueError):
    """A Cartesian or joint path is malformed (sizes, times, non-finite values, bad quaternion)."""


class PlanningError(ValueError):
    """A valid path cannot be planned: unreachable or singular via point, branch jump, limits.

    The message names the waypoint (and via point), its pose or joint values and the reason.
    """


class LimitError(PlanningError):
    """The planned trajectory exceeds joint limits; ``violations`` lists each excess."""

    def __init__(self, message: str, violations):
        super().__init__(message)
        self.violations = list(violations)
