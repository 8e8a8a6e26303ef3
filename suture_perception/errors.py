"""Exception types shared by the pure core and the adapters.

``InputError`` means the caller gave bad input (CLI exit code 2, node diagnostics ERROR);
``NotFoundError`` means the input was valid but no thread was found near the clicks
(CLI exit code 1, node diagnostics WARN).
"""


class SuturePerceptionError(Exception):
    """Base class; ``str(exc)`` is always a single line meant for a human."""


class InputError(SuturePerceptionError, ValueError):
    """Malformed or inconsistent input: image, calibration, clicks, parameters, files."""


class NotFoundError(SuturePerceptionError):
    """No suture thread could be identified near the clicks."""
