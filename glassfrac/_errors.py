"""The one exception type glassfrac raises for bad user input.

It subclasses ``ValueError`` so callers that already catch ``ValueError`` keep working; the
CLI turns it into a one-line message and exit status 2.
"""

from __future__ import annotations


class GlassfracError(ValueError):
    """Bad input: the message says what was expected, what was given and how to fix it."""
