"""The error type the command line turns into one line on stderr and exit code 2."""

__all__ = ["UserInputError", "CaseError"]


class UserInputError(ValueError):
    """Bad input from the user (a file, an option value): reported as one line, exit code 2."""


class CaseError(RuntimeError):
    """A verification case failed inside the toolkit (a bug, not bad input): exit code 1."""

    def __init__(self, case_id: str, exc: BaseException):
        super().__init__(f"case {case_id} failed: {type(exc).__name__}: {exc}")
        self.case_id = case_id
        self.original = exc
