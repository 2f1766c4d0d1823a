"""The one exception type the user sees.

Everything the harness rejects (a bad mesh, a bad config value, a grid that would overflow its
index type) raises `GridbenchError` with a message naming the file, field and value. The CLI prints
the message and exits with status 2; nothing below it ever reaches the user as a traceback.
"""


class GridbenchError(Exception):
    """A problem with the user's input or environment, explained in the message."""
