"""Exception root of spinrig. The CLI turns every :class:`SpinrigError` into exit code 2."""


class SpinrigError(Exception):
    """Base of every error spinrig raises on purpose (bad input, impossible request)."""


class ConfigError(SpinrigError, ValueError):
    """A configuration value breaks a rule; the message names the field, the value and the rule."""


class FitError(SpinrigError):
    """A time-constant fit cannot be made from the data given (too few points, no growth)."""


class SimulationError(SpinrigError):
    """The integrator failed or the state left the model's domain."""
