"""The error every layer raises for bad input: which parameter, which range.

Its own module so that the solver's lowest layers (mps.kernels) can raise it without
importing mps.params, which builds its constants from them."""


class ParameterError(ValueError):
    """A parameter outside its valid range; the message names both."""


class OutputError(OSError):
    """An output that could not be written (a full disk, a lost mount): nothing of it is left
    (the write goes to a temporary file, removed), and the message names the path."""
