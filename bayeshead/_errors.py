"""Exception types. The CLI turns these into one-line messages and exit code 1."""


class BayesheadError(Exception):
    """Base class of every error bayeshead raises on purpose."""


class InputError(BayesheadError, ValueError):
    """A value or file given by the user is not what was expected."""


class FileFormatError(BayesheadError, ValueError):
    """A file is not a bayeshead file of the expected kind or version, or is corrupt."""


class BayesheadWarning(UserWarning):
    """Something suspicious in the input that bayeshead worked around or could not check."""
