"""The one error type of the wire codec."""

from __future__ import annotations


class MessageError(ValueError):
    """A payload could not be decoded or failed validation.

    ``code`` is the machine-readable reason sent back in error replies
    (``{"error": code, "detail": str(self)}``).
    """

    def __init__(self, detail: str, code: str = "invalid_message"):
        super().__init__(detail)
        self.code = code
        self.detail = detail
