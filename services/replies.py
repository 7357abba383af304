"""Queryable helpers: decode a request, reply (JSON to JSON, else msgpack), never crash.

Every queryable of the service answers a bad request with ``reply_err`` whose
payload is ``{"code", "message"}``, and drops the query when done so the
caller does not wait for its timeout.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import zenoh

from grasp_hal.hal.errors import MessageError
from grasp_hal.hal.messages import decode_request, encode_reply
from grasp_hal.runtime.errors import RequestError

log = logging.getLogger(__name__)

JSON = zenoh.Encoding.APPLICATION_JSON
MSGPACK = zenoh.Encoding("application/msgpack")


def payload_of(query: zenoh.Query) -> bytes:
    p = query.payload
    return b"" if p is None else p.to_bytes()


def looks_json(payload: bytes) -> bool:
    """JSON text, or no payload at all (`zenoh get` without `-v`): answered in JSON, which any
    generic client prints."""
    return payload.lstrip()[:1] in (b"{", b"[", b"n", b"")


def parse_request(query: zenoh.Query, what: str) -> tuple[dict[str, Any], bool]:
    """The request map and whether it was JSON; RequestError("bad_request") otherwise."""
    payload = payload_of(query)
    try:
        request, as_json = decode_request(payload, what)
        return request, as_json or not payload.strip()
    except MessageError as exc:
        raise RequestError("bad_request", str(exc)) from None


def reply_ok(query: zenoh.Query, body: dict[str, Any], as_json: bool) -> None:
    body = {"ok": True, **body}
    query.reply(query.key_expr, encode_reply(body, as_json), encoding=JSON if as_json else MSGPACK)


def reply_error(query: zenoh.Query, err: RequestError, as_json: bool) -> None:
    query.reply_err(encode_reply(err.body(), as_json), encoding=JSON if as_json else MSGPACK)


def finish(query: zenoh.Query, body: dict[str, Any] | RequestError, as_json: bool) -> None:
    """Reply with a result or an error, then drop the query. Never raises."""
    try:
        if isinstance(body, RequestError):
            reply_error(query, body, as_json)
        else:
            reply_ok(query, body, as_json)
    except Exception as exc:  # e.g. the caller already timed out
        log.warning("reply on %s failed: %s", query.key_expr, exc)
    finally:
        try:
            query.drop()
        except Exception:
            pass


def serve(
    query: zenoh.Query, what: str, handler: Callable[[dict[str, Any]], dict[str, Any]]
) -> None:
    """Decode, run `handler(request)`, reply and drop; any exception becomes an error reply."""
    as_json = looks_json(payload_of(query))
    try:
        request, as_json = parse_request(query, what)
        body: dict[str, Any] | RequestError = handler(request)
    except RequestError as exc:
        body = exc
    except Exception as exc:  # a bug must not take the process down
        log.exception("%s: handler failed", what)
        body = RequestError("internal", f"{what}: {type(exc).__name__}: {exc}")
    finish(query, body, as_json)


# ------------------------------------------------------ request field checks


def only_keys(request: dict[str, Any], allowed: set[str], what: str) -> None:
    unknown = sorted(set(request) - allowed)
    if unknown:
        raise RequestError(
            "bad_request", f"{what}: unknown key(s) {unknown}; allowed: {sorted(allowed)}"
        )


def get_bool(request: dict[str, Any], key: str, what: str, default: bool = False) -> bool:
    v = request.get(key, default)
    if not isinstance(v, bool):
        raise RequestError("bad_request", f"{what}.{key}: expected true or false, got {v!r}")
    return v


def get_int(
    request: dict[str, Any], key: str, what: str, default: int, lo: int = 0, hi: int = 2**31 - 1
) -> int:
    v = request.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise RequestError(
            "bad_request", f"{what}.{key}: expected an integer in {lo}..{hi}, got {v!r}"
        )
    return v


def get_str(
    request: dict[str, Any], key: str, what: str, default: str = "", max_len: int = 200
) -> str:
    v = request.get(key, default)
    if not isinstance(v, str) or len(v) > max_len:
        raise RequestError(
            "bad_request", f"{what}.{key}: expected a string of at most {max_len} characters"
        )
    return v


def get_float(
    request: dict[str, Any], key: str, what: str, default: float, lo: float, hi: float
) -> float:
    v = request.get(key, default)
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float))
        or not math.isfinite(v)
        or not lo <= v <= hi
    ):
        raise RequestError(
            "bad_request", f"{what}.{key}: expected a number in [{lo}, {hi}], got {v!r}"
        )
    return float(v)
