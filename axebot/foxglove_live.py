"""``axebot up --foxglove [PORT]``: the run live in Foxglove or Lichtblick.

A Foxglove WebSocket server (``foxglove-sdk``'s, https://docs.foxglove.dev/docs/sdk, behind
the front of ``axebot/foxglove_front.py``, which lets in clients that offer the protocol's
old name too) on 127.0.0.1 only, in the launcher's process, fed by
:class:`axebot.foxglove_stream.RunStream` from the run's files as they grow: the same channels and the same message bytes that
``run.mcap`` holds at the end, about 100 ms of virtual time behind the network (the
files are flushed every 100 ms of virtual time). It reads files and never joins the
run's Zenoh session, so it can neither slow the time protocol nor need a grant in the
access control; it never starts the SDK's remote-access gateway, and nothing it does
leaves the machine.

The server's clock (the protocol's ``time`` capability) is the run's virtual time, so a
client's time axis and the messages' log times agree.
"""

from __future__ import annotations

import contextlib
import re
import sys
import threading
import warnings
from pathlib import Path
from typing import Any, Callable

from axebot.foxglove_front import SubprotocolFront

DEFAULT_PORT = 8765           # the port Foxglove's "Open connection" dialog suggests
HOST = "127.0.0.1"
POLL_S = 0.05
# topics whose last message stands until it is replaced: sent again to a client that
# subscribes later, as a latched topic would be
LATCHED = ("/scene/arena", "/goal", "/reference/path")
ROBOT_PREFIX = re.compile(r"^/robot\d+(?=/)")      # a fleet's robot K >= 2 (axebot/foxglove_stream.py)


def latched(topic: str) -> bool:
    """One of LATCHED, robot 1's or under a fleet robot's prefix (``/robot2/goal``)."""
    return ROBOT_PREFIX.sub("", topic) in LATCHED


class LiveServer:
    """The server and the thread that feeds it; :meth:`close` stops both."""

    def __init__(self, run_dir: Path, port: int = DEFAULT_PORT) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import foxglove
            from foxglove.websocket import Capability
        from axebot.foxglove_stream import RunStream

        self._foxglove = foxglove
        self._stream = RunStream(run_dir)
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._last: dict[str, Any] = {}
        self._resend: set[str] = set()
        self._lock = threading.Lock()
        from network.errors import UserError
        try:
            # the SDK's own server, on a free loopback port behind the front (axebot/foxglove_front.py)
            self._server = foxglove.start_server(
                name=f"axebot {Path(run_dir).name}", host=HOST, port=0, context=self._context,
                capabilities=[Capability.Time], server_listener=_listener(self._on_subscribe),
                session_id=Path(run_dir).name)
        except RuntimeError as err:      # the SDK's FoxgloveError
            raise UserError(f"--foxglove {port}: cannot serve on {HOST}:{port} ({err})") from None
        try:
            self._front = SubprotocolFront(HOST, port, self._server.port)
        except OSError as err:           # e.g. a port in use
            self._server.stop()
            raise UserError(f"--foxglove {port}: cannot serve on {HOST}:{port} ({err.strerror or err})") from None
        self.port = self._front.port
        self.url = f"ws://{HOST}:{self.port}"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name="foxglove-live", daemon=True)
        self._thread.start()

    def _on_subscribe(self, topic: str) -> None:
        if latched(topic):
            with self._lock:
                self._resend.add(topic)

    def _pump(self) -> None:
        try:
            while not self._stop.wait(POLL_S):
                self._publish(self._stream.poll())
            self._publish(self._stream.poll(final=True))
        except (OSError, ValueError) as err:
            # a viewer's trouble must not end the run: say it once, the run goes on
            print(f"axebot: the Foxglove stream stopped ({type(err).__name__}: {err}); the run goes on",
                  file=sys.stderr, flush=True)

    def _publish(self, messages: list) -> None:
        for msg in messages:
            channel = self._channels.get(msg.topic)
            if channel is None:
                spec = self._stream.channels[msg.topic]
                schema = self._foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                               data=spec.schema_data)
                channel = self._channels[msg.topic] = self._foxglove.Channel(
                    msg.topic, schema=schema, message_encoding=spec.message_encoding, context=self._context)
            channel.log(msg.data, log_time=msg.t_ns)
            if latched(msg.topic):
                self._last[msg.topic] = msg
        with self._lock:
            again, self._resend = self._resend, set()
        for topic in sorted(again):
            if topic in self._last:
                self._channels[topic].log(self._last[topic].data, log_time=self._last[topic].t_ns)
        if messages:
            self._server.broadcast_time(messages[-1].t_ns)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self._server.stop()
        self._front.close()

    def __enter__(self) -> "LiveServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _listener(on_subscribe: Callable[[str], None]) -> Any:
    """The SDK's ServerListener (whose other callbacks do nothing) hearing subscriptions."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            on_subscribe(channel.topic)

    return Listener()


def serving(run_dir: Path, port: int | None, json_output: bool = False) -> Any:
    """A context that serves the run on ``port`` (None: no server) and says where, on
    stdout (stderr when stdout carries the JSON summary), at once: a pipe must see it
    before the run ends."""
    if port is None:
        return contextlib.nullcontext()
    server = LiveServer(run_dir, port)
    print(f"  Foxglove       {server.url}   (Foxglove or Lichtblick: open connection, Foxglove WebSocket; "
          "docs/viewing.md)", file=sys.stderr if json_output else sys.stdout, flush=True)
    return server
