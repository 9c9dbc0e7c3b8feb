"""The one exception type that commands turn into a short message and a non-zero exit."""


class UtmrError(Exception):
    """A user-facing failure: bad input, a refused overwrite, a file that cannot be read.

    The message must name the file or value at fault, in one or two lines.
    """
