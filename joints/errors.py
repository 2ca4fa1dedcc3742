"""Named exceptions of forcestate; the CLI turns each into one line on stderr."""


class ForcestateError(Exception):
    """Base of every error forcestate raises on purpose."""


class InputError(ForcestateError, ValueError):
    """Bad input: a file, field, column, row or argument with a bad value.

    The message names where the problem is and the offending value.
    """


class OutOfRangeError(ForcestateError, ValueError):
    """A state outside the range a joint law is valid over, under policy ``"error"``."""


class NumericalError(ForcestateError, ArithmeticError):
    """Numerical trouble: a singular fit, a diverging integration, a failed solve."""
