"""The web view's HTTP edge, served by aiohttp (https://docs.aiohttp.org/en/stable/web.html)
in a thread of its own with its own event loop.

aiohttp reads the requests: the request line and headers (a Content-Length that is not
digits, a header line over 8 190 bytes: 400), the body's size (``client_max_size``: 413),
and idle or stalled connections (``keepalive_timeout``, which aiohttp also applies before
the first request: a connection that has not sent a whole request within
``REQUEST_TIMEOUT_S`` is closed). Here: which routes exist, the Host and Origin rules, the
token a goal needs beyond loopback, a body that must arrive whole within
``REQUEST_TIMEOUT_S`` (408), and every error as a JSON answer ``{"ok": false, "error"}``.
The views' work (reading files, the Zenoh query of a goal) runs in the loop's worker
threads, so a slow query never holds the loop.
"""

from __future__ import annotations

import asyncio
import json
import logging
import socket
import threading
from http import HTTPStatus
from typing import TYPE_CHECKING, Any, Awaitable, Callable

from aiohttp import web
from aiohttp.http_exceptions import HttpProcessingError

from network.errors import UserError

if TYPE_CHECKING:
    from axebot.web_view import WebView

log = logging.getLogger(__name__)


class _ClientFaults(logging.Filter):
    """aiohttp logs a request it cannot parse with its traceback, after answering it 400:
    that is the client's fault, answered, and not the terminal's business; anything else
    it logs stays, in one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        err = record.exc_info[1] if record.exc_info else None
        if isinstance(err, (HttpProcessingError, ConnectionError)):
            return False
        if err is not None:
            record.msg, record.args = f"{record.getMessage()}: {type(err).__name__}: {err}", ()
            record.exc_info = record.exc_text = None
        return True


_server_log = logging.getLogger(__name__ + ".server")
_server_log.addFilter(_ClientFaults())

MAX_BODY_BYTES = 4096
REQUEST_TIMEOUT_S = 5.0        # a whole request, headers and body: a client that stalls is let go
TOKEN_HEADER = "X-Axebot-Token"
START_TIMEOUT_S = 10.0


class BadRequest(UserError):
    """A request this server cannot read (a robot the run does not have): HTTP 400."""


def listening_socket(host: str, port: int) -> socket.socket:
    """Bound and listening at once, so a taken port is an OSError where the view is made."""
    family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


def _json(code: int, obj: Any) -> web.Response:
    try:
        body = json.dumps(obj, allow_nan=False)
    except ValueError as err:           # a NaN the browser's JSON.parse would refuse
        code, body = HTTPStatus.INTERNAL_SERVER_ERROR, json.dumps({"ok": False, "error": str(err)})
    return web.Response(status=code, text=body, content_type="application/json")


def _refuse(code: int, error: str) -> web.Response:
    return _json(code, {"ok": False, "error": error})


async def _no_sniffing(request: web.Request, response: web.StreamResponse) -> None:
    response.headers["Cache-Control"] = "no-store"
    response.headers["X-Content-Type-Options"] = "nosniff"


class ViewServer:
    """The routes of :class:`axebot.web_view.WebView` on ``(host, port)``: ``start()``, ``address``, ``close()``."""

    def __init__(self, view: "WebView", host: str, port: int) -> None:
        self.view = view
        self._sock = listening_socket(host, port)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        host, bound = self.address
        names = {host, f"[{host}]"} | ({"localhost"} if host in ("127.0.0.1", "::1") else set())
        self.hosts = frozenset(f"{name}:{bound}" for name in names)       # what a request's Host may be
        self.origins = frozenset(f"http://{h}" for h in self.hosts)
        self.not_found = 0            # requests for pages that do not exist (the page asks for none)
        self._loop = asyncio.new_event_loop()
        self._runner: web.AppRunner | None = None
        self._ready = threading.Event()
        self._failed: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, name="web-view", daemon=True)

    def start(self) -> None:
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S) or self._failed is not None:
            raise OSError(f"the web view's server did not start ({self._failed or 'timed out'})")

    def close(self) -> None:
        if self._thread.is_alive():
            if self._runner is not None:
                try:
                    asyncio.run_coroutine_threadsafe(self._runner.cleanup(), self._loop).result(timeout=10)
                except Exception as err:      # the run is ending: say so, do not stop the end
                    log.error("web view: closing: %s: %s", type(err).__name__, err)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()
        self._sock.close()

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._open())
        except BaseException as err:
            self._failed = err
            return
        finally:
            self._ready.set()
        self._loop.run_forever()

    async def _open(self) -> None:
        app = web.Application(client_max_size=MAX_BODY_BYTES, middlewares=[self._edge])
        app.router.add_get("/", self._page)
        app.router.add_get("/index.html", self._page)
        app.router.add_get("/api/scene", self._scene)
        app.router.add_get("/api/state", self._state)
        app.router.add_post("/api/goal", self._goal)
        app.on_response_prepare.append(_no_sniffing)
        # lingering_time: after an answer to a request whose body did not come whole, how
        # long the rest is read and thrown away before the connection closes
        self._runner = web.AppRunner(app, access_log=None, logger=_server_log, keepalive_timeout=REQUEST_TIMEOUT_S,
                                     lingering_time=1.0, shutdown_timeout=1.0, handle_signals=False)
        await self._runner.setup()
        await web.SockSite(self._runner, self._sock).start()

    @web.middleware
    async def _edge(self, request: web.Request,
                    handler: Callable[[web.Request], Awaitable[web.StreamResponse]]) -> web.StreamResponse:
        """The Host rule first; every error as JSON; a bug one logged line and a 500."""
        # DNS rebinding: a page of another site that resolves its name to 127.0.0.1 sends
        # its own Host, which is not ours
        if request.headers.get("Host") not in self.hosts:
            return _refuse(HTTPStatus.MISDIRECTED_REQUEST, "unknown Host")
        try:
            return await handler(request)
        except web.HTTPException as err:
            if err.status == HTTPStatus.NOT_FOUND:
                self.not_found += 1
                return _refuse(err.status, f"no such page {request.path[:80]}")
            if err.status == HTTPStatus.METHOD_NOT_ALLOWED:
                return _refuse(err.status, "GET /, /api/scene, /api/state; POST /api/goal")
            if err.status == HTTPStatus.REQUEST_ENTITY_TOO_LARGE:
                return _refuse(err.status, f"a goal is a small JSON object (at most {MAX_BODY_BYTES} bytes)")
            return _refuse(err.status, err.reason)
        except (ConnectionError, asyncio.CancelledError):
            raise                                  # the client is gone: nothing to answer
        except Exception as err:
            log.error("web view: %s %s: %s: %s", request.method, request.path[:80], type(err).__name__, err)
            return _refuse(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(err).__name__}: {err}")

    async def _page(self, request: web.Request) -> web.Response:
        return web.Response(body=self.view.page, content_type="text/html", charset="utf-8")

    async def _scene(self, request: web.Request) -> web.Response:
        return _json(HTTPStatus.OK, self.view.scene)

    async def _state(self, request: web.Request) -> web.Response:
        try:
            robot = self.view.robot_of(request.query.getall("robot", [None])[-1])
        except BadRequest as err:
            return _refuse(HTTPStatus.BAD_REQUEST, str(err))
        return _json(HTTPStatus.OK, await self._loop.run_in_executor(None, self.view.state, robot))

    async def _goal(self, request: web.Request) -> web.Response:
        origin = request.headers.get("Origin")
        # a JSON body cannot come from another origin without a CORS preflight, which this
        # server never grants; an Origin header, when sent, must be our own
        if (request.content_type != "application/json"
                or (origin is not None and origin.rstrip("/") not in self.origins)):
            return _refuse(HTTPStatus.FORBIDDEN, "a goal comes as JSON from this page")
        if not self.view.token_ok(request.headers.get(TOKEN_HEADER)):
            return _refuse(HTTPStatus.FORBIDDEN, "this view asks a goal for its token: "
                           "open the page at the address with ?token= that axebot up printed")
        length = request.content_length
        if length is None:
            return _refuse(HTTPStatus.LENGTH_REQUIRED, "a goal is a JSON object, sent with its Content-Length")
        if length == 0:
            return _refuse(HTTPStatus.BAD_REQUEST, "a goal is a JSON object; this body is empty")
        if length > MAX_BODY_BYTES:
            return _refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                           f"a goal is a small JSON object (at most {MAX_BODY_BYTES} bytes)")
        body = b""
        try:
            async with asyncio.timeout(REQUEST_TIMEOUT_S):
                while len(body) < length and (chunk := await request.content.read(length - len(body))):
                    body += chunk
        except TimeoutError:
            pass
        if len(body) < length:
            answer = _refuse(HTTPStatus.REQUEST_TIMEOUT, f"Content-Length {length} but {len(body)} bytes "
                             f"came within {REQUEST_TIMEOUT_S:g} s")
            answer.force_close()            # the rest of the body, if it comes, is no request
            return answer
        try:
            return _json(HTTPStatus.OK, await self._loop.run_in_executor(None, self.view.goal, body))
        except BadRequest as err:
            return _refuse(HTTPStatus.BAD_REQUEST, str(err))
        except UserError as err:
            return _refuse(HTTPStatus.UNPROCESSABLE_ENTITY, str(err))
