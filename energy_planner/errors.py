"""Errors raised by the numerical core for bad input.

Bad input raises; a well-posed problem that cannot be solved (infeasible, out of time,
not converged) is returned as a value with a status (see ``trajectory.result``). Every
error names the offending field so that a node can tell its caller what to fix.
"""


class EnergyPlannerError(Exception):
    """Base class of the core's errors.

    Args:
        field: Path of the offending field, e.g. ``"waypoints[1].positions"``; empty when
            the error concerns the request as a whole.
        reason: What is wrong with it.
    """

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f'{field}: {reason}' if field else reason)

    def __reduce__(self):
        # Pickled with its own arguments (it crosses process boundaries).
        return type(self), (self.field, self.reason)


class ConfigError(EnergyPlannerError):
    """A robot or cell configuration file is missing, malformed or inconsistent.

    ``field`` is ``"<file>: <key>"``.
    """


class InvalidRequestError(EnergyPlannerError):
    """A request is malformed: wrong length, NaN/inf, out of range, contradictory flags."""


class UnknownRobotError(EnergyPlannerError):
    """The request names a robot that is not loaded."""


class InfeasibleError(EnergyPlannerError):
    """A well-formed request that has no solution, e.g. an unreachable tool pose."""
