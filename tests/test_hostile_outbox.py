"""A node's own answer, in sequence and well formed, with hostile contents in its outbox:
checked at the hub's edge. A node that breaks the time protocol is that node's fault,
unplugged like a dead node while the run goes on; the world's breaking it ends the run,
named. Nothing a node says raises inside the hub."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from axebot.inline import InlineRun
from network import scenario as scenarios
from network.conductor import ParticipantFailed
from network.window import CAN, ETH, INPUT, REPLY, SIGNAL, Envelope, Step

WINDOW = 40                  # the hostile item goes into this window's answer
FUTURE = 10**12              # a time past any window of these runs: only the rest of the item is wrong

times = st.one_of(st.integers(-2**62, 2**62), st.text(max_size=3), st.none(), st.floats(allow_nan=True),
                  st.just(0), st.booleans())
kinds = st.one_of(st.sampled_from([CAN, ETH, SIGNAL, INPUT, REPLY, "xx", ""]), st.integers(), st.none())
leaves = st.one_of(st.integers(-2**40, 2**40), st.binary(max_size=10), st.text(max_size=4), st.booleans(),
                   st.none(), st.floats(allow_nan=False))
payloads = st.recursive(leaves, lambda inner: st.lists(inner, max_size=6), max_leaves=12)
hostile = st.builds(Envelope, times, kinds, payloads)


def run_with(role: str, item: Envelope, tmp_path) -> InlineRun:
    run = InlineRun(scenarios.load("point"), tmp_path / "run", 0.6)
    node = run.participants[role]
    advance, windows = node.advance, [0]

    def hostile_advance(t_start_ns, t_end_ns, inbox):
        step = advance(t_start_ns, t_end_ns, inbox)
        windows[0] += 1
        if windows[0] == WINDOW:
            return Step([*step.outbox, item], step.reached_ns, step.lookahead_ns, step.sample_ns)
        return step

    node.advance = hostile_advance
    return run


def in_window_and_well_formed(item: Envelope) -> bool:
    return isinstance(item.t_ns, int) and not isinstance(item.t_ns, bool) and item.t_ns >= 0


@pytest.mark.slow
@pytest.mark.parametrize("role", ["psoc", "mbed", "netpc"])
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(item=hostile)
def test_a_nodes_hostile_outbox_item_unplugs_that_node_and_the_run_goes_on(role, item, tmp_path):
    run = run_with(role, item, tmp_path)
    stats = run.run()                                   # never raises: the node is the one at fault
    lost = run.conductor.lost
    assert set(lost) <= {role}
    if role in lost:
        assert stats["lost_nodes"] == {role: pytest.approx(lost[role] / 1e9)}
    else:
        assert in_window_and_well_formed(item)          # only an item the protocol admits is let through
    assert stats["t_virtual_s"] == pytest.approx(0.6)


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
