"""Exceptions of the model, each a ValueError so callers can catch user mistakes as one kind."""


class DescriptionError(ValueError):
    """A robot description (YAML) is invalid; the message names the file, key and expectation."""


class IKError(ValueError):
    """A pose cannot be reached; the message says why (distance outside the workspace, singular)."""
