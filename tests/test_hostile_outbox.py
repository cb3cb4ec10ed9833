"""A node's own answer, in sequence and well formed, with hostile contents in its outbox:
checked at the hub's edge. A node that breaks the time protocol is that node's fault,
unplugged like a dead node while the run goes on; the world's breaking it ends the run,
named. Nothing a node says raises inside the hub: inline through the conductor the hub
runs, and across processes from a Zenoh session holding the node's own credential."""

from __future__ import annotations

import math
import os
import signal
import threading

import pytest

from network import access, keys, run_files, zenoh_config
from network.conductor import ParticipantFailed
from network.seal import DONE, GRANT
from network.window import CAN, REPLY, SIGNAL, Done, Envelope, decode_grant, encode_done
from harness import fuzz_campaign as fc
from harness.live_run import LiveRun, wait_for

FUTURE = 10**12              # a time past any window of these runs: only the rest of the item is wrong


def run_with(role: str, item: Envelope, tmp_path):
    return fc.with_hostile_answer(role, item, tmp_path / "run")


@pytest.mark.slow
def test_every_node_kinds_hostile_outbox_item_unplugs_that_node_or_ends_the_run_named(tmp_path):
    """The campaign's ``outbox`` target (harness/fuzz_campaign.py), every node kind."""
    result = fc.outbox_target(48, tmp_path)
    assert result.count == 48 and not result.failures, "\n\n".join(result.failures[:5])
    assert all(result.notes.get(f"{role}_unplugged", 0) > 0 for role in ("psoc", "mbed", "netpc")), result.notes


@pytest.mark.parametrize("item, why", [
    (Envelope("soon", CAN, [0x100, False, False, 1, b"\x01"]), "envelope time 'soon'"),
    (Envelope(FUTURE, CAN, [0x100, False, False, 1]), "can envelope with a payload of the wrong shape"),
    (Envelope(-10**15, CAN, [0x100, False, False, 1, b"\x01"]), "envelope time -1000000000000000"),
    (Envelope(FUTURE, "warp", None), "unknown envelope kind 'warp'"),
    (Envelope(FUTURE, REPLY, "yes"), "re envelope with a payload of the wrong shape"),
])
def test_the_attacks_of_the_review_are_each_named_and_unplug_the_psoc(item, why, tmp_path):
    run = run_with("psoc", item, tmp_path)
    stats = run.run()
    assert list(run.conductor.lost) == ["psoc"] and stats["t_virtual_s"] == pytest.approx(0.6)
    assert math.isfinite(stats["lost_nodes"]["psoc"])
    reason = run.conductor.loss_reasons["psoc"]
    assert reason.startswith("broke the time protocol: outbox item ") and why in reason


def test_the_world_breaking_the_protocol_ends_the_run_and_is_named(tmp_path):
    run = run_with("plant", Envelope(FUTURE, SIGNAL, "not a reading"), tmp_path)
    with pytest.raises(ParticipantFailed, match="plant: broke the time protocol: outbox item [0-9]+: sig envelope with a payload of the wrong shape"):
        run.run()


@pytest.mark.slow
@pytest.mark.parametrize("role, item, why", [
    ("psoc", Envelope("soon", CAN, [0x100, False, False, 1, b"\x01"]), "envelope time 'soon'"),
    ("mbed", Envelope(FUTURE, CAN, [0x100, False, False, 1]), "can envelope with a payload of the wrong shape"),
    ("netpc", Envelope(-10**15, "eth", ["netpc", "mbed", b"x"]), "envelope time -1000000000000000"),
])
def test_a_sessions_answer_with_the_nodes_own_credential_unplugs_that_node_of_a_live_run(role, item, why, tmp_path):
    """The node stopped (SIGSTOP), its grant answered in sequence by another session with the
    node's credential: the real hub names that node, unplugs it, and the run goes on."""
    import zenoh
    run = LiveRun(tmp_path / "run", "--scenario", "idle", "--speed", "1")
    pid = None
    try:
        info = run.wait_running()
        pid = info["pids"][role]
        grants, fresh = [], threading.Event()
        session = zenoh.open(zenoh_config.client_config(info["router"], access.credential(run.run_dir, role)))
        seal = access.seal(run.run_dir, role)      # the credential file holds the node's seal key
        try:
            def on_grant(sample):
                grants.append(decode_grant(seal.open(GRANT, sample.payload.to_bytes())))
                fresh.set()
            session.declare_subscriber(keys.grant(info["key_prefix"], role), on_grant)
            assert fresh.wait(30)
            os.kill(pid, signal.SIGSTOP)
            # the last grant is the one the stopped node will not answer: none comes after it
            while fresh.wait(1.0):
                fresh.clear()
            grant = grants[-1]
            session.put(keys.done(info["key_prefix"], role), seal.close(DONE, encode_done(
                Done(grant.seq, role, [item], None, grant.t_end_ns, grant.t_end_ns))))
            assert wait_for(lambda: (run.run_dir / run_files.FAILURE).exists(), 30)
        finally:
            session.close()
        failure = run_files.read_json(run.run_dir, run_files.FAILURE)
        assert failure["role"] == role and failure["run_goes_on"] is True, failure
        assert failure["reason"].startswith("broke the time protocol: outbox item ") and why in failure["reason"]
        assert failure["t_virtual_s"] == pytest.approx(grant.t_start_ns / 1e9, abs=0.2)
        status = run.status()
        assert role in status["nodes"]["hub"]["lost_nodes"]
        run.wait_virtual(1.0)                            # the rest of the run goes on
        assert run.proc.poll() is None
    finally:
        if pid is not None:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        run.close()
