"""User-facing errors: one clear line, exit status 2 from the CLI."""


class UserError(ValueError):
    """Bad input from the user: a file, field or value that does not fit.

    The message names the file, element or field; the CLI prints it on one
    line and exits with status 2, without a traceback.
    """
