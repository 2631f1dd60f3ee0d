"""Exceptions that carry a message a user can act on."""


class UserError(Exception):
    """Bad input (file, argument, recording): the message says what is wrong and where."""
