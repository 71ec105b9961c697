"""The viewer against hostile pages (issue 25.6): a bound on websocket connections, and one
terminal line per kind of bad message.

Anyone who reaches the viewer's port can open connections and send anything. Before: 200 open
connections (every one is sent every mesh update, encoded and written for it alone) took a new
page from 25 to 15 updates a second, and each malformed message ended its connection with
viser's traceback on the terminal (3,700 lines, 280 tracebacks, for the 320 messages of
``tests/viewer/test_viewer_hostile.py``).

:func:`guarded_viser_server` starts viser's server with its websocket handler wrapped (viser
offers no hook ahead of its own: it builds the client's state, replays the scene to it and only
then calls ``on_client_connect``):

- a connection is refused while its address holds ``CONNECTIONS_PER_ADDRESS`` open ones (an
  IPv6 address counts by its /64, the block one machine is given) or the viewer holds
  ``CONNECTIONS_TOTAL`` in all: at its HTTP upgrade request (429, 503), or, for one that got
  past it in a burst, dropped before viser sees it. A page of another viser version is refused
  there too (viser prints a line for each one);
- an exception of viser's handler (a message that is not msgpack, truncated, not a message, of
  an unknown type or with wrong fields), of its message handlers (a GUI value of the wrong
  type), and a malformed HTTP request are one line per kind on stderr; the rest are counted
  (:attr:`ConnectionGuard.counts`). The connection that sent an unreadable message is closed
  (1007), as viser closed it; the viewer serves the others on.

Behind a proxy every page has the proxy's address: eight tabs in all.
"""

from __future__ import annotations

import contextlib
import contextvars
import http
import inspect
import ipaddress
import logging
import sys
import threading
import traceback
import warnings
from collections import Counter
from collections.abc import Awaitable, Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import viser

#: Open websocket connections one client address may hold: a user's tabs of the viewer.
CONNECTIONS_PER_ADDRESS = 8
#: Open websocket connections the viewer serves in all (every one costs each mesh update).
CONNECTIONS_TOTAL = 64

_HTTP_STATUS = {"address": http.HTTPStatus.TOO_MANY_REQUESTS, "total": http.HTTPStatus.SERVICE_UNAVAILABLE}
# The address of the connection a coroutine serves: set by the wrapped handler, inherited by
# the tasks viser starts for the connection (its message consumer, and the handler tasks that
# consumer starts), so a failing message handler can name the page that sent the message.
_PEER: contextvars.ContextVar[str] = contextvars.ContextVar("surfanim_viewer_peer", default="a page")
# viser's server is started in its thread while ``ViserServer.__init__`` waits; one guarded
# start at a time keeps ``websockets.asyncio.server.serve`` swapped for one guard only.
_STARTING = threading.Lock()


def address_key(peer: Any) -> str:
    """The address a connection counts against.

    Parameters
    ----------
    peer : tuple or None
        The socket's peer name (``(host, port)``, ``(host, port, flow, scope)`` for IPv6).

    Returns
    -------
    str
        The host; an IPv6 host by its /64 (``2001:db8::/64``: one machine may hold the whole
        block), an IPv4-mapped one as IPv4; ``"unknown"`` without a peer.
    """
    if not peer:
        return "unknown"
    host = str(peer[0])
    try:
        ip = ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        return host
    if isinstance(ip, ipaddress.IPv6Address):
        if ip.ipv4_mapped is not None:
            return str(ip.ipv4_mapped)
        if not ip.is_loopback:
            return str(ipaddress.ip_network(f"{ip}/64", strict=False))
    return str(ip)


def refusal(
    open_by_address: Mapping[str, int],
    address: str,
    *,
    per_address: int = CONNECTIONS_PER_ADDRESS,
    total: int = CONNECTIONS_TOTAL,
) -> str | None:
    """Why a new connection from ``address`` is refused, or None when it is served.

    Parameters
    ----------
    open_by_address : mapping of str to int
        Open connections per address (:func:`address_key`).
    address : str
        The new connection's.
    per_address, total : int
        The bounds.

    Returns
    -------
    str or None
        ``"address"`` (``address`` holds ``per_address``), ``"total"`` (the viewer holds
        ``total``) or None.
    """
    if open_by_address.get(address, 0) >= per_address:
        return "address"
    if sum(open_by_address.values()) >= total:
        return "total"
    return None


def raised_in(exc: BaseException, function: str) -> bool:
    """Whether ``function`` is among the frames ``exc`` went through."""
    return any(frame.f_code.co_name == function for frame, _ in traceback.walk_tb(exc.__traceback__))


def is_viser_page(subprotocol: str | None, version: str) -> bool:
    """Whether a connection's subprotocol is that of viser's page of ``version`` (viser's own
    test: ``viser-v`` and the version)."""
    return subprotocol is not None and subprotocol.startswith("viser-v") and subprotocol[7:].strip() == version


class ConnectionGuard:
    """The bounds and the terminal lines of one viewer's server (:func:`guarded_viser_server`).

    Parameters
    ----------
    per_address, total : int
        The bounds on open connections.
    verbose : bool
        Print the traceback of an error that is not a malformed message, besides its line.

    Attributes
    ----------
    open : Counter
        Open websocket connections per address.
    counts : Counter
        Events per kind: ``("refused", "address")``, ``("refused", "total")``,
        ``("refused", "version")``, ``("unreadable", TYPE)``, ``("not applied", TYPE)``,
        ``("bad request", TYPE)``, ``("failed", TYPE)``: the first of each kind is a line on
        stderr; ``("no request", "EOFError")`` (a connection closed before its request, as a
        browser's spare one is) is only counted.
    """

    def __init__(
        self, per_address: int = CONNECTIONS_PER_ADDRESS, total: int = CONNECTIONS_TOTAL, verbose: bool = False
    ):
        self.per_address, self.total, self.verbose = per_address, total, verbose
        self.open: Counter[str] = Counter()
        self.counts: Counter[tuple[str, str]] = Counter()
        self.websocket_server: Any = None  # websockets' Server, once viser has started it
        self._log_filter = _HandshakeNoise(self)

    # -- terminal -------------------------------------------------------------------------

    def note(self, kind: tuple[str, str], line: str, exc: BaseException | None = None) -> None:
        """Count an event of ``kind``; the first of its kind is ``line`` on stderr."""
        self.counts[kind] += 1
        if self.counts[kind] == 1:
            print(f"viewer: {line}; further ones of this kind are not shown", file=sys.stderr, flush=True)
            if self.verbose and exc is not None:
                traceback.print_exception(exc, file=sys.stderr)

    def _refuse(self, why: str, address: str) -> None:
        held = (
            f"{address} holds {self.per_address}, the most one address may"
            if why == "address"
            else f"the viewer serves {self.total}, the most it may"
        )
        self.note(("refused", why), f"refused a connection from {address} ({held})")

    # -- viser's server -------------------------------------------------------------------

    def process_request(self, serve_http: Callable | None) -> Callable:
        """``serve_http`` (viser's page server) behind the bound: an upgrade to a websocket
        is answered 429 or 503 while its address or the viewer is full, before the upgrade."""

        def guarded(connection: Any, request: Any) -> Any:
            if request.headers.get("Upgrade", "").lower() == "websocket":
                address = address_key(connection.remote_address)
                why = refusal(self.open, address, per_address=self.per_address, total=self.total)
                if why is not None:
                    self._refuse(why, address)
                    return connection.respond(_HTTP_STATUS[why], "too many connections to the viewer\n")
            return None if serve_http is None else serve_http(connection, request)

        return guarded

    def handler(self, serve_page: Callable[[Any], Awaitable[None]]) -> Callable[[Any], Awaitable[None]]:
        """``serve_page`` (viser's websocket handler) behind the bound, its exceptions one
        line per kind."""
        import viser
        from websockets.frames import CloseCode

        async def guarded(connection: Any) -> None:
            address = address_key(connection.remote_address)
            # The upgrade was checked; a burst of upgrades can pass that check together.
            why = refusal(self.open, address, per_address=self.per_address, total=self.total)
            if why is not None:
                self._refuse(why, address)
                connection.transport.abort()  # no closing handshake to wait for
                return
            # Counted until its close is done: a peer that never answers a close holds its
            # place for close_timeout (10 s), not a place beyond the bound.
            self.open[address] += 1
            _PEER.set(address)
            try:
                if not is_viser_page(connection.subprotocol, viser.__version__):
                    offered = (connection.subprotocol or "none")[:40]
                    self.note(
                        ("refused", "version"),
                        f"refused a page of another viser version from {address} ({offered}, this is "
                        f"{viser.__version__}: reload the page)",
                    )
                    client = (connection.subprotocol or "viser-vunknown")[7:].strip()[:40] or "unknown"
                    await connection.close(
                        CloseCode.PROTOCOL_ERROR, f"Version mismatch. Client: {client}, Server: {viser.__version__}"
                    )
                    return
                await serve_page(connection)
            except Exception as exc:  # noqa: BLE001 - one line per kind; viser has torn the client down
                kind = type(exc).__name__
                if raised_in(exc, "_message_consumer"):
                    self.note(("unreadable", kind), f"ignored a malformed message from {address} ({kind})")
                    await connection.close(CloseCode.INVALID_DATA, "malformed message")
                else:
                    self.note(("failed", kind), f"error serving {address}: {_one_line(exc)}", exc)
                    await connection.close(CloseCode.INTERNAL_ERROR)
            finally:
                self.open[address] -= 1
                if self.open[address] <= 0:
                    del self.open[address]

        return guarded

    def dispatch(self, handle: Callable[[Any, Any], Awaitable[None]]) -> Callable[[Any, Any], Awaitable[None]]:
        """A message dispatcher of viser's whose exceptions (a handler that could not apply a
        client's message) are one line per kind, not a task's traceback."""

        async def guarded(client_id: Any, message: Any) -> None:
            try:
                await handle(client_id, message)
            except Exception as exc:  # noqa: BLE001 - one line per kind; the connection goes on
                kind = type(exc).__name__
                self.note(
                    ("not applied", kind),
                    f"ignored a {type(message).__name__} from {_PEER.get()} that could not be applied ({kind})",
                )

        return guarded

    def install(self, server: viser.ViserServer) -> None:
        """Hook the message dispatch of ``server`` (a started ``viser.ViserServer``) and of each
        connection, and the handshake log of its websockets server."""
        # viser has no hook for its handlers' exceptions: its server's dispatcher, and each
        # connection's, is replaced on the instance (viser looks it up there for every message).
        websock: Any = server._websock_server
        websock._handle_incoming_message = self.dispatch(websock._handle_incoming_message)

        def per_connection(connection: Any) -> None:
            connection._handle_incoming_message = self.dispatch(connection._handle_incoming_message)

        websock.on_client_connect(per_connection)
        logging.getLogger("websockets.server").addFilter(self._log_filter)
        _filter_deserialization_warnings()

    def close(self) -> None:
        """Remove the log filter (the server is stopped)."""
        logging.getLogger("websockets.server").removeFilter(self._log_filter)


class _HandshakeNoise(logging.Filter):
    """websockets' log of this server's failed handshakes (a malformed HTTP request, a client
    gone mid-request): one line per kind (viser silences them only from its first page
    request on)."""

    def __init__(self, guard: ConnectionGuard):
        super().__init__()
        self.guard = guard

    def filter(self, record: logging.LogRecord) -> bool:
        connection = getattr(record, "websocket", None)
        server = getattr(connection, "server", None)
        if record.msg != "opening handshake failed" or server is None or server is not self.guard.websocket_server:
            return True  # another message, or another server's
        exc = record.exc_info[1] if record.exc_info else None
        if exc is not None and isinstance(exc.__cause__, EOFError):
            # Closed before a request: a browser's spare connection (Chromium opens one with
            # each page), not a malformed request.
            self.guard.counts[("no request", "EOFError")] += 1
            return False
        kind = type(exc).__name__ if exc is not None else record.getMessage()
        address = address_key(getattr(connection, "remote_address", None))
        self.guard.note(("bad request", kind), f"refused a malformed request from {address} ({kind})")
        return False


def _one_line(exc: BaseException) -> str:
    from surfanim.wording import error_line

    return error_line(exc)


def _filter_deserialization_warnings() -> None:
    """viser warns for each value of a client's message whose length differs from its field's
    (``[viser] [1, 2] does not match annotation ...``, two lines per distinct value, so a page
    can fill the terminal) and goes on with the value as sent: that warning, and only where
    viser reads a message, is not shown (``filterwarnings`` keeps one copy of a filter)."""
    from viser.infra import _messages

    lines, first = inspect.getsourcelines(_messages._prepare_for_deserialization)
    for offset, text in enumerate(lines):
        if "warnings.warn(" in text:
            warnings.filterwarnings(
                "ignore",
                message=r"\[viser\] .* does not match annotation",
                category=UserWarning,
                module=r"viser\.infra\._messages",
                lineno=first + offset,
            )


@contextlib.contextmanager
def _serving_through(guard: ConnectionGuard) -> Iterator[None]:
    """While viser starts its server, ``websockets.asyncio.server.serve`` hands it the guarded
    handler and page server, and the guard the websockets server."""
    import websockets.asyncio.server as websockets_server

    serve = websockets_server.serve

    def guarded_serve(handler: Any, *args: Any, process_request: Any = None, **kwargs: Any) -> Any:
        served = serve(guard.handler(handler), *args, process_request=guard.process_request(process_request), **kwargs)
        guard.websocket_server = served.server
        return served

    with _STARTING:
        websockets_server.serve = guarded_serve  # type: ignore[misc,assignment]
        try:
            yield
        finally:
            websockets_server.serve = serve  # type: ignore[misc]


def guarded_viser_server(
    host: str,
    port: int,
    *,
    per_address: int = CONNECTIONS_PER_ADDRESS,
    total: int = CONNECTIONS_TOTAL,
    verbose: bool = False,
) -> tuple[viser.ViserServer, ConnectionGuard]:
    """A started ``viser.ViserServer`` on ``host:port`` behind a :class:`ConnectionGuard`.

    Parameters
    ----------
    host : str
    port : int
        viser moves on to a free port when it is busy.
    per_address, total : int
        The bounds on open websocket connections.
    verbose : bool
        Tracebacks of errors that are not a client's malformed message.

    Returns
    -------
    (viser.ViserServer, ConnectionGuard)

    Raises
    ------
    RuntimeError
        viser started its server without ``websockets.asyncio.server.serve`` (another viser
        version): the bound would not hold.
    """
    import viser

    guard = ConnectionGuard(per_address, total, verbose=verbose)
    with _serving_through(guard):
        server = viser.ViserServer(host=host, port=port, verbose=False)
    if guard.websocket_server is None:
        server.stop()
        raise RuntimeError("viser started its websocket server another way: the viewer's connections are not bounded")
    guard.install(server)
    return server, guard


__all__ = [
    "CONNECTIONS_PER_ADDRESS",
    "CONNECTIONS_TOTAL",
    "ConnectionGuard",
    "address_key",
    "guarded_viser_server",
    "is_viser_page",
    "raised_in",
    "refusal",
]
