"""The one exception type the user sees.

Everything the harness rejects (a bad mesh, a bad config value, a grid that would overflow its
index type) raises `GridbenchError` with a message naming the file, field and value. The CLI prints
the message and exits with status 2; nothing below it ever reaches the user as a traceback.
What the harness accepts but the user should know about (faces dropped from a file, a test switched
for precision) goes through `warn`: one line on stderr, the same shape as an error.
"""

import sys


class GridbenchError(Exception):
    """A problem with the user's input or environment, explained in the message."""


def warn(message: str) -> None:
    """One line on stderr: something was accepted that the user should know about."""
    print(f"warning: {message}", file=sys.stderr, flush=True)
