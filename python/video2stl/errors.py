"""Exceptions raised by the kernel and the pipeline."""

from __future__ import annotations


class ParseError(ValueError):
    """A formula text that does not follow the grammar.

    Attributes:
        position: 0-based character offset of the offending token.
        token: the offending token's text (empty at the end of the input).
    """

    def __init__(self, message: str, position: int, token: str) -> None:
        super().__init__(message)
        self.position = position
        self.token = token
