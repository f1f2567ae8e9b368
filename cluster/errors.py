"""Errors that reach the user as one line and exit status 2."""


class UserError(Exception):
    """Bad input from the user: a file, an argument, a document.

    The CLI prints ``npr-cluster: <message>`` and exits with status 2, without a
    traceback. The message must name what is wrong (the field, the file, the
    value).
    """

    exit_code = 2
