"""Exception root of spinrig. The CLI and the nodes end on a :class:`SpinrigError` with a one-line
message and its :attr:`~SpinrigError.exit_code`: 2 for bad input, 1 for a run that failed, 3 for a
run that worked but found no result. 0 only with a result."""

EXIT_BAD_INPUT = 2
"""Exit code of a refused input: an argument, parameter, configuration or file (argparse's too)."""
EXIT_RUN_FAILED = 1
"""Exit code of a run on valid input that failed (the integrator, a cluster, a node, a viewer, a
full disk)."""
EXIT_NO_RESULT = 3
"""Exit code of a run that read its input and ran to its end but has no result: replay and
calibrate --recording without a T_nut fit (too short a recording, a constant attitude)."""


class SpinrigError(Exception):
    """Base of every error spinrig raises on purpose; by default bad input or an impossible request."""

    exit_code = EXIT_BAD_INPUT


class RunFailure(SpinrigError):
    """A run on valid input failed (exit code 1). A module's error class for such failures derives
    from this and from the module's own error class, so that callers catching the latter see both."""

    exit_code = EXIT_RUN_FAILED


class NoResult(SpinrigError):
    """The run worked but produced no result (exit code 3); the message says why."""

    exit_code = EXIT_NO_RESULT


class ConfigError(SpinrigError, ValueError):
    """A configuration value breaks a rule; the message names the field, the value and the rule."""


class FitError(SpinrigError):
    """A time-constant fit cannot be made from the data given (too few points, no growth)."""


class SimulationError(RunFailure):
    """The integrator failed or the state left the model's domain."""
