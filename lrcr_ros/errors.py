"""Errors a user can act on: one clear message, raised before any tensor work."""


class InputError(ValueError):
    """A bad input (file, image, parameter): the message names what is wrong."""
