"""The package's exceptions. Bad wire bytes raise :class:`ilc.wire.WireError` (a ValueError)."""

from __future__ import annotations

from .messages import ErrorCode


class IlcError(Exception):
    """Base of every failure talking to the server."""


class ServerError(IlcError):
    """The server answered with an ErrorReply; ``code`` is its name (``e.code == "conflict"``)."""

    def __init__(self, code: ErrorCode, message: str, key: str = ""):
        super().__init__(f"server refused{' on ' + key if key else ''}: {code}: {message}")
        self.code = code
        self.message = message
        self.key = key


class NoReply(IlcError):
    """Nobody answered within the timeout (no server, or one restarting)."""

    def __init__(self, key: str, endpoints: list[str], timeout: float):
        super().__init__(
            f"no reply on {key} within {timeout * 1000:.0f} ms (endpoints {endpoints}); is the server running?"
        )
        self.key = key


class Denied(IlcError):
    """The query closed with no reply long before the timeout while a server was visible:
    access control refused it (or nothing serves the key)."""

    def __init__(self, key: str, after: float, timeout: float):
        super().__init__(
            f"request on {key} was denied by access control: the query closed with no reply after "
            f"{after * 1000:.0f} ms, long before the {timeout * 1000:.0f} ms timeout (or nothing serves {key})"
        )
        self.key = key


class LinkError(IlcError):
    """Zenoh could not open the session or carry out an operation."""


class UnexpectedReply(IlcError):
    """A valid reply of a different message type than the request asks for."""

    def __init__(self, key: str, expected: str, got: str):
        super().__init__(f"expected a {expected} on {key}, got a {got}")
        self.expected = expected
        self.got = got


class NotOwner(IlcError):
    """Every reply to a request on an axis's key came from a session other than the one that
    holds the axis's owner token, and none from the owner: nothing was taken."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"no reply on {key} from the axis's owner: {reason}")
        self.key = key
        self.reason = reason


class UnsafeInput(IlcError):
    """An input outside the plant's own limits: it was not handed to the drive."""

    def __init__(self, axis: str, trial: int, violation: str):
        super().__init__(f"refusing to drive axis {axis} trial {trial}: {violation}")
        self.axis = axis
        self.trial = trial
        self.violation = violation
