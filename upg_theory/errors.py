"""The error type the command line turns into one line on stderr and exit code 2."""

__all__ = ["UserInputError"]


class UserInputError(ValueError):
    """Bad input from the user (a file, an option value): reported as one line, exit code 2."""
