"""Exceptions raised by the kernel and the pipeline.

Every exception class the package defines derives from :class:`Video2STLError`, and also from
the built-in exception a caller would expect (``ValueError`` for bad input, ``RuntimeError``
for a failed external call, ``LookupError`` for a missing cache entry), so ``except
Video2STLError`` catches the package's own errors and ``except ValueError`` keeps working.
The kernel's argument checks raise the built-in ``ValueError``, ``KeyError`` and ``TypeError``
directly, except for parse errors, which are :class:`ParseError`.
"""

from __future__ import annotations


class Video2STLError(Exception):
    """Base of the exceptions the package defines."""


class ParseError(Video2STLError, ValueError):
    """A formula text that does not follow the grammar.

    Attributes:
        position: 0-based character offset of the offending token.
        token: the offending token's text (empty at the end of the input).
    """

    def __init__(self, message: str, position: int, token: str) -> None:
        super().__init__(message)
        self.position = position
        self.token = token
