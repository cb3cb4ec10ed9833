"""The port ``axebot up --foxglove`` prints: a front that lets both names of the Foxglove
WebSocket protocol in.

``foxglove-sdk``'s server accepts only the subprotocol ``foxglove.sdk.v1`` and answers any
other handshake with a bare HTTP 400. ``foxglove.websocket.v1`` is the same protocol under
its first name (foxglove/ws-protocol's spec; Lichtblick and Flora added the new name beside
the old one for that reason), and it is what ``@foxglove/ws-protocol``'s ``FoxgloveClient``
and older Foxglove and Lichtblick apps offer. The front listens on 127.0.0.1, reads a
client's handshake and hands the connection to the SDK's server (on another loopback
port): unchanged when it offers ``foxglove.sdk.v1``; with ``foxglove.websocket.v1``
renamed to ``foxglove.sdk.v1`` in the request and back in the answer when it offers only
the old name; refused with an HTTP 400 that names both when it offers neither. After the
handshake it copies bytes both ways and looks at none of them.
"""

from __future__ import annotations

import re
import socket
import threading

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
OLD_SUBPROTOCOL = "foxglove.websocket.v1"
MAX_HEAD_BYTES = 64 * 1024
HANDSHAKE_TIMEOUT_S = 10.0
_PROTOCOL_HEADER = re.compile(rb"^sec-websocket-protocol:[ \t]*(.*?)[ \t]*\r\n", re.IGNORECASE | re.MULTILINE)


def offered_subprotocols(head: bytes) -> list[str]:
    """Every subprotocol a handshake's ``Sec-WebSocket-Protocol`` headers list, in order."""
    return [name.strip() for value in _PROTOCOL_HEADER.findall(head)
            for name in value.decode("latin-1").split(",") if name.strip()]


def with_subprotocol(head: bytes, name: str) -> bytes:
    """``head`` with its ``Sec-WebSocket-Protocol`` headers replaced by one naming ``name``."""
    header = b"Sec-WebSocket-Protocol: " + name.encode() + b"\r\n"
    stripped = _PROTOCOL_HEADER.sub(b"", head)
    first_line_end = stripped.index(b"\r\n") + 2
    return stripped[:first_line_end] + header + stripped[first_line_end:]


def refusal(offered: list[str]) -> bytes:
    body = (f"This is a Foxglove WebSocket server (axebot up --foxglove). It speaks the Foxglove WebSocket "
            f"protocol under the subprotocol {SDK_SUBPROTOCOL} or its first name {OLD_SUBPROTOCOL}; this request "
            f"offered {', '.join(offered) if offered else 'no subprotocol'}. Connect with Foxglove, Lichtblick or "
            f"a Foxglove WebSocket client (docs/viewing.md).\n").encode()
    return (b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain; charset=utf-8\r\n"
            b"Content-Length: " + str(len(body)).encode() + b"\r\nConnection: close\r\n\r\n" + body)


def _read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    """An HTTP head (through its blank line) and whatever came after it; b"" heads on EOF."""
    data = b""
    while b"\r\n\r\n" not in data:
        if len(data) > MAX_HEAD_BYTES:
            return b"", b""
        chunk = sock.recv(4096)
        if not chunk:
            return b"", b""
        data += chunk
    end = data.index(b"\r\n\r\n") + 4
    return data[:end], data[end:]


class SubprotocolFront:
    """Listens on ``host:port`` (0: any free port, then in :attr:`port`) and hands every
    connection to the server on ``host:backend_port``; :meth:`close` ends them all."""

    def __init__(self, host: str, port: int, backend_port: int) -> None:
        self._host, self._backend_port = host, backend_port
        self._listener = socket.create_server((host, port))
        self.port = self._listener.getsockname()[1]
        self._lock = threading.Lock()
        self._sockets: set[socket.socket] = set()
        self._threads: list[threading.Thread] = []
        self._closed = False
        self._accepting = threading.Thread(target=self._accept, name="foxglove-front", daemon=True)
        self._accepting.start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:               # the listener closed: close() was called
                return
            if not self._track(client):
                client.close()
                return
            self._spawn(self._serve, client)

    def _spawn(self, target, *args) -> None:
        thread = threading.Thread(target=target, args=args, name="foxglove-front-conn", daemon=True)
        with self._lock:
            self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()

    def _track(self, sock: socket.socket) -> bool:
        with self._lock:
            if self._closed:
                return False
            self._sockets.add(sock)
            return True

    def _serve(self, client: socket.socket) -> None:
        backend = None
        try:
            client.settimeout(HANDSHAKE_TIMEOUT_S)
            head, rest = _read_head(client)
            if not head:
                return
            offered = offered_subprotocols(head)
            renamed = SDK_SUBPROTOCOL not in offered and OLD_SUBPROTOCOL in offered
            if SDK_SUBPROTOCOL not in offered and not renamed:
                client.sendall(refusal(offered))
                return
            backend = socket.create_connection((self._host, self._backend_port), timeout=HANDSHAKE_TIMEOUT_S)
            if not self._track(backend):
                return
            backend.sendall((with_subprotocol(head, SDK_SUBPROTOCOL) if renamed else head) + rest)
            answer, rest = _read_head(backend)
            if not answer:
                return
            if renamed and answer.startswith(b"HTTP/1.1 101"):
                answer = with_subprotocol(answer, OLD_SUBPROTOCOL)
            client.sendall(answer + rest)
            client.settimeout(None)
            backend.settimeout(None)
            self._spawn(_copy, backend, client)
            _copy(client, backend)
        except OSError:
            pass                          # a client that went away: its connection only
        finally:
            for sock in (client, backend):
                if sock is not None:
                    self._forget(sock)

    def _forget(self, sock: socket.socket) -> None:
        with self._lock:
            self._sockets.discard(sock)
        _shut(sock)
        sock.close()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            sockets, threads = list(self._sockets), list(self._threads)
        _shut(self._listener)
        self._listener.close()
        for sock in sockets:
            _shut(sock)
        self._accepting.join()
        for thread in threads:
            thread.join()


def _copy(src: socket.socket, dst: socket.socket) -> None:
    """Bytes from ``src`` to ``dst`` until ``src`` ends; then ``dst`` hears the end too."""
    try:
        while chunk := src.recv(65536):
            dst.sendall(chunk)
    except OSError:
        pass
    _shut(dst)


def _shut(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
