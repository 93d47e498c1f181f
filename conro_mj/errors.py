"""The one exception root for bad input: the command line turns it (and only it) into
`error: ...` and exit 2; anything else escaping is a bug and shows its traceback."""

from __future__ import annotations


class InputError(ValueError):
    """Input (a file, an option, a spec, a parameter) that the package refuses; the
    message is one line naming what is wrong."""
