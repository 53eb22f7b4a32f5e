"""User-facing errors.

Every problem caused by user input (a scenario file, a plan file, a CLI flag,
a config value) is raised as :class:`ThorInputError` with a message that names
the offending item.  The CLI turns it into a one-line message and exit code 2;
library users can catch it like any ``ValueError``.
"""


class ThorInputError(ValueError):
    """Bad user input: the message names the file, key or value at fault."""
