"""The Zenoh key space of proto/README.md, under one namespace."""

from __future__ import annotations

import re
from typing import Optional

from .wire import MAX_AXIS_ID_LEN

DEFAULT_NAMESPACE = "ilc"

_AXIS_ID = re.compile(r"[A-Za-z0-9_-]+")
#: A Zenoh session id as ``Session.zid()`` prints it: lowercase hex.
_SESSION_ID = re.compile(r"[0-9a-f]{1,32}")


def validate_axis_id(axis: str) -> str:
    """``axis`` if it can name an axis (1–64 ASCII letters, digits, ``-``, ``_``), else ValueError."""
    return _validate_name(axis, "axis id")


def validate_task_name(task: str) -> str:
    """``task`` if it can name a task of an axis (the axis-id rule), else ValueError."""
    return _validate_name(task, "task name")


def _validate_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not name:
        raise ValueError(f"invalid {what} {name!r}: is empty")
    if len(name.encode()) > MAX_AXIS_ID_LEN:
        raise ValueError(f"invalid {what} {name[:72]!r}: is longer than {MAX_AXIS_ID_LEN} bytes")
    if not _AXIS_ID.fullmatch(name) or not name.isascii():
        raise ValueError(f"invalid {what} {name!r}: may only contain ASCII letters, digits, '-' and '_'")
    return name


class Keys:
    """Builds the keys of one namespace (one or more ``/``-separated chunks, no ``* $ ? #``)."""

    def __init__(self, namespace: str = DEFAULT_NAMESPACE):
        if not namespace:
            raise ValueError("invalid key namespace '': is empty")
        if any(not chunk for chunk in namespace.split("/")):
            raise ValueError(f"invalid key namespace {namespace!r}: has an empty chunk (leading, trailing or double '/')")
        if any(c in "*$?#" or c.isspace() or not c.isprintable() for c in namespace):
            raise ValueError(f"invalid key namespace {namespace!r}: contains one of '*', '$', '?', '#' or whitespace")
        self.namespace = namespace

    def _axis(self, axis: str, leaf: str) -> str:
        return f"{self.namespace}/axis/{axis}/{leaf}"

    def trial(self, axis: str) -> str:
        return self._axis(validate_axis_id(axis), "trial")

    def status(self, axis: str) -> str:
        return self._axis(validate_axis_id(axis), "status")

    def status_all(self) -> str:
        return self._axis("*", "status")

    def history(self, axis: str) -> str:
        return self._axis(validate_axis_id(axis), "history")

    def export(self, axis: str) -> str:
        return self._axis(validate_axis_id(axis), "export")

    def progress(self, axis: str) -> str:
        return self._axis(validate_axis_id(axis), "progress")

    def progress_all(self) -> str:
        return self._axis("*", "progress")

    def admin(self) -> str:
        return f"{self.namespace}/admin"

    def plant_token(self, axis: str) -> str:
        return f"{self.namespace}/alive/plant/{validate_axis_id(axis)}"

    def server_tokens(self) -> str:
        return f"{self.namespace}/alive/server/*"

    def owners_of(self, axis: str) -> str:
        """Every owner token of ``axis``: ``<ns>/owner/axis/<id>/<server>[/<session>]``."""
        return f"{self.namespace}/owner/axis/{validate_axis_id(axis)}/*/**"

    def owner_session(self, key: str, axis: str) -> tuple[bool, Optional[str]]:
        """Whether ``key`` is an owner token of ``axis``, and the Zenoh session id it names
        (None for a server that names none), as Rust's ``Keys::ownership_of`` reads it."""
        prefix = f"{self.namespace}/owner/axis/{axis}/"
        if not key.startswith(prefix):
            return False, None
        chunks = key[len(prefix):].split("/")
        if len(chunks) > 2 or not _AXIS_ID.fullmatch(chunks[0]):
            return False, None
        if len(chunks) == 1:
            return True, None
        if not _SESSION_ID.fullmatch(chunks[1]):
            return False, None
        return True, chunks[1]
