"""A Zenoh session bound to one namespace, with request/reply in ILC messages, set up as the
Rust link (link/src/link.rs) sets up its own.

Multicast scouting is always off and gossip is off unless a Zenoh file turns it on, so peers
meet only through the endpoints given. A query gets one reply or none:

- a reply: decoded; an ErrorReply raises :class:`ServerError`;
- Zenoh's own ``Timeout`` error reply, or nothing within the timeout: :class:`NoReply`;
- the query closed with no reply within half the timeout: if some server's liveliness token
  is visible it was refused by access control (:class:`Denied`), else the router had no
  server behind it (one restarting) and it is a :class:`NoReply` like a timeout.

A plant resends after a NoReply and stops at a Denied. On an axis's keys a plant takes only a
reply from the session holding the axis's owner token (:meth:`Link.request_from_owner`).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import socket
import time
from typing import Optional, Sequence

import zenoh

from .errors import Denied, LinkError, NoReply, NotOwner, ServerError
from .keys import Keys
from .messages import ErrorReply, Message, decode, encode

DEFAULT_TIMEOUT = 5.0
#: Grace on top of Zenoh's own query timeout before giving up on the reply channel.
CHANNEL_GRACE = 0.2
#: How long a query closed unanswered looks for a server's liveliness token.
SERVER_CHECK = 1.0
MODES = ("peer", "client")

log = logging.getLogger("ilc.link")

_CLOSED = object()


def _as_list(endpoints: Optional[str | Sequence[str]]) -> list[str]:
    if endpoints is None:
        return []
    if isinstance(endpoints, str):
        return [endpoints]
    return list(endpoints)


def with_free_port(endpoint: str) -> str:
    """``tcp/HOST:0`` or ``tls/HOST:0`` with 0 replaced by a port that is free now."""
    address, sep, options = endpoint.partition("#")
    protocol, _, sock = address.partition("/")
    host, _, port = sock.rpartition(":")
    if protocol not in ("tcp", "tls") or port != "0":
        return endpoint
    with socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET) as s:
        s.bind((host.strip("[]"), 0))
        free = s.getsockname()[1]
    return f"{protocol}/{host}:{free}{sep}{options}"


def zenoh_config(
    mode: str,
    connect: list[str],
    listen: list[str],
    timeout: float,
    zenoh_config_file: Optional[str] = None,
) -> zenoh.Config:
    """The file if any, then scouting off, the mode and the endpoints on top (as link.rs)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")

    def insert(key: str, value: str) -> None:
        try:
            z.insert_json5(key, value)
        except Exception as e:  # zenoh raises its own ZError
            raise LinkError(f"zenoh `{key}` = {value}: {e}") from None

    if zenoh_config_file is not None:
        try:
            z = zenoh.Config.from_file(os.fspath(zenoh_config_file))
        except Exception as e:
            raise LinkError(f"zenoh config file {zenoh_config_file}: {e}") from None
    else:
        z = zenoh.Config()
        insert("scouting/gossip/enabled", "false")
    insert("scouting/multicast/enabled", "false")
    file_sets_mode = zenoh_config_file is not None and z.get_json("mode") != '"peer"'
    # A file's own mode stands unless client mode was asked for.
    if not file_sets_mode or mode == "client":
        insert("mode", json.dumps(mode))
    if connect:
        insert("connect/endpoints", json.dumps(connect))
    if listen:
        insert("listen/endpoints", json.dumps(listen))
    elif zenoh_config_file is None:
        # Zenoh's default peer listens on every interface; we listen only where told to.
        insert("listen/endpoints", "[]")
    if mode == "client":
        # Keep trying the endpoints for one request timeout, then fail instead of hanging.
        insert("connect/timeout_ms", str(int(timeout * 1000)))
        insert("connect/exit_on_failure", "true")
    return z


class Link:
    """An open Zenoh session: ``Link(connect="tcp/127.0.0.1:7447")``.

    ``mode`` is ``"peer"`` (the default, as for the Rust binaries) or ``"client"``; a client
    that reaches none of its endpoints within ``timeout`` seconds fails to open. Port 0 in a
    ``listen`` endpoint is replaced by a free port.
    """

    def __init__(
        self,
        connect: Optional[str | Sequence[str]] = None,
        *,
        listen: Optional[str | Sequence[str]] = None,
        mode: str = "peer",
        namespace: str = "ilc",
        timeout: float = DEFAULT_TIMEOUT,
        zenoh_config_file: Optional[str] = None,
    ):
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
        self.keys = Keys(namespace)
        self.mode = mode
        self.connect = _as_list(connect)
        self.listen = [with_free_port(e) for e in _as_list(listen)]
        self.timeout = float(timeout)
        #: The owner tokens last seen per axis: (session ids, tokens naming none).
        self._owners: dict[str, tuple[set[str], int]] = {}
        config = zenoh_config(mode, self.connect, self.listen, self.timeout, zenoh_config_file)
        try:
            self.session = zenoh.open(config)
        except Exception as e:
            raise LinkError(
                f"cannot open a zenoh {mode} session (connect {self.connect}, listen {self.listen}): {e}"
            ) from None

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Closes the session, undeclaring everything declared on it."""
        if not self.session.is_closed():
            self.session.close()

    def _query(self, key: str, payload: bytes, target: zenoh.QueryTarget) -> "queue.SimpleQueue":
        replies: queue.SimpleQueue = queue.SimpleQueue()
        try:
            self.session.get(
                key,
                zenoh.handlers.Callback(replies.put, lambda: replies.put(_CLOSED)),
                target=target,
                # Replies for distinct keys all count; the server sends one per axis.
                consolidation=zenoh.ConsolidationMode.NONE,
                # A request (and its reply) waits for a full queue instead of being dropped.
                congestion_control=zenoh.CongestionControl.BLOCK,
                timeout=self.timeout,
                payload=payload,
            )
        except Exception as e:
            raise LinkError(f"zenoh failed to query {key}: {e}") from None
        return replies

    def request(self, key: str, msg: Message, payload: Optional[bytes] = None) -> Message:
        """Sends ``msg`` (or its already encoded ``payload``) to the queryable on ``key`` and
        decodes the first reply."""
        return self._first_reply(key, msg, payload, None)

    def request_from_owner(self, axis: str, key: str, msg: Message, payload: Optional[bytes] = None) -> Message:
        """:meth:`request` on one of ``axis``'s keys, taking only a reply from the session that
        holds the axis's owner token ``<ns>/owner/axis/<id>/<server>/<session>``: any other
        reply is logged and dropped while the owner's may still come, and if none does it
        raises :class:`NotOwner`. Where the link cannot tell (a reply without a replier id, or
        owner tokens naming no session) the reply is taken, as Rust's link does."""
        return self._first_reply(key, msg, payload, axis)

    def _first_reply(self, key: str, msg: Message, payload: Optional[bytes], owner_of: Optional[str]) -> Message:
        payload = encode(msg) if payload is None else payload
        sent = time.monotonic()
        replies = self._query(key, payload, zenoh.QueryTarget.BEST_MATCHING)
        deadline = sent + self.timeout + CHANNEL_GRACE
        dropped = None
        while True:
            try:
                reply = replies.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            if reply is _CLOSED:
                after = time.monotonic() - sent
                if dropped is None and after < self.timeout / 2 and self.server_visible():
                    raise Denied(key, after, self.timeout)
                break
            if _is_timeout(reply):
                break
            if owner_of is not None:
                dropped = self._refusal(owner_of, reply)
                if dropped is not None:
                    log.warning("axis %s: dropping a reply on %s: %s", owner_of, key, dropped)
                    continue
            return _decode_reply(key, reply)
        if dropped is not None:
            raise NotOwner(key, dropped)
        raise self._no_reply(key)

    def _refusal(self, axis: str, reply: zenoh.Reply) -> Optional[str]:
        """Why ``reply`` to a request on ``axis`` may not be taken; None if it may. The owners
        are looked up again only for a session not seen owning the axis before."""
        replier = reply.replier_id
        if replier is None:
            return None
        zid = str(replier.zid)
        sessions, unnamed = self._owners.get(axis, (set(), 0))
        if zid in sessions:
            return None
        sessions, unnamed = self._owners_now(axis)
        self._owners[axis] = (sessions, unnamed)
        if zid in sessions or (not sessions and unnamed):
            return None
        if not sessions:
            return f"session {zid} answered for axis {axis}, but no server holds the owner token of axis {axis}"
        return (
            f"session {zid} answered for axis {axis}, but the owner token of axis {axis} is held by "
            f"session {', '.join(sorted(sessions))}"
        )

    def _owners_now(self, axis: str) -> tuple[set[str], int]:
        """The session ids the owner tokens of ``axis`` name, and how many name none."""
        sessions: set[str] = set()
        unnamed = 0
        for key in self._liveliness_keys(self.keys.owners_of(axis)):
            is_owner, session = self.keys.owner_session(key, axis)
            if is_owner and session is None:
                unnamed += 1
            elif is_owner:
                sessions.add(session)
        return sessions, unnamed

    def _liveliness_keys(self, key_expr: str) -> list[str]:
        """The keys of the liveliness tokens matching ``key_expr`` visible now."""
        replies: queue.SimpleQueue = queue.SimpleQueue()
        try:
            self.session.liveliness().get(
                key_expr,
                zenoh.handlers.Callback(replies.put, lambda: replies.put(_CLOSED)),
                timeout=min(self.timeout, SERVER_CHECK),
            )
        except Exception:
            return []
        deadline = time.monotonic() + SERVER_CHECK + CHANNEL_GRACE
        keys = []
        while True:
            try:
                reply = replies.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return keys
            if reply is _CLOSED:
                return keys
            if reply.ok is not None:
                keys.append(str(reply.ok.key_expr))

    def request_all(self, key: str, msg: Message) -> list[Message]:
        """Sends ``msg`` to every queryable matching ``key`` (a wildcard, say) and decodes every
        reply that arrives within the timeout; any ErrorReply fails the call."""
        replies = self._query(key, encode(msg), zenoh.QueryTarget.ALL)
        deadline = time.monotonic() + self.timeout + CHANNEL_GRACE
        out = []
        while True:
            try:
                reply = replies.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return out
            if reply is _CLOSED:
                return out
            out.append(_decode_reply(key, reply))

    def server_visible(self) -> bool:
        """Whether some server's liveliness token is visible."""
        return bool(self._liveliness_keys(self.keys.server_tokens()))

    def _no_reply(self, key: str) -> NoReply:
        return NoReply(key, self.connect or self.listen, self.timeout)


def _is_timeout(reply: zenoh.Reply) -> bool:
    """The error reply Zenoh makes itself when a query's timeout passes."""
    err = reply.err
    return err is not None and err.payload.to_bytes() == b"Timeout"


def _decode_reply(key: str, reply: zenoh.Reply) -> Message:
    sample = reply.ok
    if sample is None:
        reason = reply.err.payload.to_bytes().decode(errors="replace")
        raise LinkError(f"zenoh failed to answer the query on {key}: {reason}")
    msg = decode(sample.payload.to_bytes())
    if isinstance(msg, ErrorReply):
        raise ServerError(msg.code, msg.message, key)
    return msg
