"""The refusal of a request, as every layer above the HAL raises it."""

from __future__ import annotations

from typing import Any


class RequestError(Exception):
    """A request refused; `code` is machine readable, `message` for people."""

    def __init__(self, code: str, message: str, **details: Any) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.details = details

    def body(self) -> dict[str, Any]:
        return {"ok": False, "code": self.code, "message": self.message, **self.details}
