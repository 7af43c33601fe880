"""The Zenoh key space of proto/README.md, under one namespace."""

from __future__ import annotations

import re

from .wire import MAX_AXIS_ID_LEN

DEFAULT_NAMESPACE = "ilc"

_AXIS_ID = re.compile(r"[A-Za-z0-9_-]+")


def validate_axis_id(axis: str) -> str:
    """``axis`` if it can name an axis (1–64 ASCII letters, digits, ``-``, ``_``), else ValueError."""
    if not isinstance(axis, str) or not axis:
        raise ValueError(f"invalid axis id {axis!r}: is empty")
    if len(axis.encode()) > MAX_AXIS_ID_LEN:
        raise ValueError(f"invalid axis id {axis[:72]!r}: is longer than {MAX_AXIS_ID_LEN} bytes")
    if not _AXIS_ID.fullmatch(axis) or not axis.isascii():
        raise ValueError(f"invalid axis id {axis!r}: may only contain ASCII letters, digits, '-' and '_'")
    return axis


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
