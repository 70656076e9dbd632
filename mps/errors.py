"""The error every layer raises for bad input: which parameter, which range.

Its own module so that the solver's lowest layers (mps.kernels) can raise it without
importing mps.params, which builds its constants from them."""


class ParameterError(ValueError):
    """A parameter outside its valid range; the message names both."""
