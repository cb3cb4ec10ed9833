"""One contract, two transports: the scripted network of test_window_protocol.py run
through ``InlineTransport`` (one process, direct calls) and through ``ZenohTransport``
(grants and answers encoded and carried by Zenoh on loopback, each participant served by
its own ``ParticipantHost`` and session, as a node process serves its own), in the manner
of python-can's ``back2back_test.py``: the same suite on every transport, and the same
participants must see the same run on each.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import queue
import socket
import threading

import pytest
import zenoh

from network import keys, zenoh_config
from network.conductor import Conductor, ConductorConfig
from network.host import InlineTransport, ParticipantHost
from network.hub import ZenohTransport
from network.media import Media
from network.pacer import Pacer
from network.seal import DONE, GRANT, Seal
from network.window import Done, decode_grant, encode_done
from tests.conftest import MS
from tests.test_window_protocol import SCENARIO, Plant, Reader, Scripted, _network

PREFIX = "axebot/contract"
ATTACH_TIMEOUT_S = 30.0
END_NS = 40 * MS


def scripted(seed: int) -> list:
    return [Plant(), Reader("psoc", seed, END_NS), Scripted("mbed", seed, END_NS), Scripted("netpc", seed, END_NS)]


@contextlib.contextmanager
def inline(parts):
    yield InlineTransport(parts)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _seal(role: str) -> Seal:
    return Seal(role, hashlib.sha256(role.encode()).digest())


def _serve(part, session: zenoh.Session, stop: threading.Event, forge_with: Seal | None = None) -> None:
    """A node process's loop in a thread: each grant to the role through its host, the answer back,
    both sealed with the role's key as a node process does."""
    seal = _seal(part.role)
    host = ParticipantHost(part)
    grants: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    session.declare_subscriber(keys.grant(PREFIX, part.role), lambda s: grants.put(s.payload.to_bytes()))
    done = session.declare_publisher(keys.done(PREFIX, part.role), express=True,
                                     congestion_control=zenoh.CongestionControl.BLOCK)
    token = session.liveliness().declare_token(keys.alive_token(PREFIX, part.role, str(session.info.zid())))
    try:
        while not stop.is_set() and not host.closed:
            try:
                data = grants.get(timeout=0.05)
            except queue.Empty:
                continue
            grant = decode_grant(seal.open(GRANT, data))
            if forge_with is not None:       # an answer to this very grant, first, from a link in between
                done.put(forge_with.close(DONE, encode_done(Done(grant.seq, part.role, error="forged"))))
            done.put(seal.close(DONE, encode_done(host.handle(grant))))
    finally:
        token.undeclare()


@contextlib.contextmanager
def over_zenoh(parts, forged: dict[str, Seal] | None = None):
    """``forged``: roles whose every answer is preceded by a forged one, sealed with the key given."""
    forged = forged or {}
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    stop = threading.Event()
    with contextlib.ExitStack() as stack:
        stack.enter_context(zenoh.open(zenoh_config.router_config(endpoint)))
        hub = stack.enter_context(zenoh.open(zenoh_config.client_config(endpoint)))
        threads = []
        for part in parts:
            session = stack.enter_context(zenoh.open(zenoh_config.client_config(endpoint)))
            threads.append(threading.Thread(target=_serve, args=(part, session, stop, forged.get(part.role)),
                                            daemon=True))
        stack.callback(lambda: [t.join(10) for t in threads])
        stack.callback(stop.set)
        for t in threads:
            t.start()
        transport = ZenohTransport(hub, PREFIX, {p.role: _seal(p.role) for p in parts}, logging.getLogger("contract"))
        transport.wait_attached(ATTACH_TIMEOUT_S, stop)
        yield transport


TRANSPORTS = {"inline": inline, "zenoh": over_zenoh}


# the Zenoh runs are cross-thread and on loopback sockets, seconds each: the slow lane
@pytest.fixture(params=["inline", pytest.param("zenoh", marks=pytest.mark.slow)])
def transport(request):
    return TRANSPORTS[request.param]


def run_through(transport, parts, seed: int):
    media = Media(_network(), SCENARIO, seed)
    with transport(parts) as carrier:
        conductor = Conductor(carrier, media, ConductorConfig(END_NS), Pacer(None))
        conductor.run()
    return media, conductor


@pytest.mark.parametrize("seed", [1, 7, 4242])
def test_the_participants_see_the_run_they_see_inline(transport, seed):
    reference = scripted(seed)
    _, inline_conductor = run_through(inline, reference, seed)
    parts = scripted(seed)
    media, conductor = run_through(transport, parts, seed)
    assert [p.log for p in parts[1:]] == [p.log for p in reference[1:]]
    assert parts[0].pins == reference[0].pins                 # the passive plant saw every pin change
    assert (conductor.t_ns, conductor.seq) == (inline_conductor.t_ns, inline_conductor.seq)
    assert any(entry[0] == "got" for p in parts[1:] for entry in p.log)   # the run carried messages


def test_no_message_is_late_and_every_read_gets_its_sample(transport):
    parts = scripted(3)
    media, _ = run_through(transport, parts, 3)
    lateness = media.stats()["delivery_lateness"]
    assert lateness and all(v["max_ns"] == 0 for v in lateness.values()), lateness
    assert not parts[1].reads
    assert [entry for entry in parts[1].log if entry[0] == "sample"]


def test_no_participant_is_lost_in_a_clean_run(transport):
    parts = scripted(5)
    with transport(parts) as carrier:
        Conductor(carrier, Media(_network(), SCENARIO, 5), ConductorConfig(END_NS), Pacer(None)).run()
        assert carrier.dead_roles() == []


@pytest.mark.slow
@pytest.mark.parametrize("key", ["another role's", "no"])
def test_an_answer_not_sealed_with_the_roles_key_is_dropped_and_counted(key):
    """What a link in between (a relay) could send as a node: an answer to the very grant
    the hub waits on, before the node's own. With any key but the node's it is counted and
    dropped, and the run is the inline run."""
    seed = 11
    reference = scripted(seed)
    _, inline_conductor = run_through(inline, reference, seed)
    parts = scripted(seed)
    wrong = _seal("mbed") if key == "another role's" else Seal("psoc", bytes(32))
    media = Media(_network(), SCENARIO, seed)
    with over_zenoh(parts, forged={"psoc": wrong}) as carrier:
        conductor = Conductor(carrier, media, ConductorConfig(END_NS), Pacer(None))
        conductor.run()
        psoc_windows = conductor.clocks["psoc"].grants
        assert carrier.malformed == psoc_windows > 0
    assert [p.log for p in parts[1:]] == [p.log for p in reference[1:]]
    assert (conductor.t_ns, conductor.seq) == (inline_conductor.t_ns, inline_conductor.seq)
