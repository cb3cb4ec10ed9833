"""The CAN medium: arbitration, timing, response times (Davis et al. 2007), determinism."""

import math

import can
import pytest

from network.can.frame import IFS_BITS, frame_length_bits
from network.can.medium import CanMedium, ErrorFrame, FrameDelivered, TxConfirmed
from network import scenario
from network.errors import ConfigError
from axebot.networks import resolve
from network.media import Media

BIT = 1000   # ns at 1 Mbit/s


def msg(can_id, data=b"\x00", ext=False, remote=False):
    return can.Message(arbitration_id=can_id, data=b"" if remote else data, is_extended_id=ext,
                       is_remote_frame=remote, dlc=len(data))


def delivered(events):
    return [e for e in events if isinstance(e, FrameDelivered)]


def bus(*names, **kw):
    med = CanMedium(**kw)
    for n in names:
        med.attach(n)
    return med


def test_single_frame_timing_exact():
    med = bus("a", "b")
    m = msg(0x123, bytes.fromhex("00CA22FF5566AADF"))
    med.submit("a", 5_000, m)
    (ev, conf) = med.advance(1_000_000)
    assert isinstance(ev, FrameDelivered) and isinstance(conf, TxConfirmed)
    assert ev.start_ns == 5_000 and ev.t_ns == 5_000 + 112 * BIT
    assert ev.msg.timestamp == pytest.approx(ev.t_ns / 1e9)
    assert ev.sender == "a" and ev.receivers == ("b",)


@pytest.mark.parametrize("bitrate", [125_000, 250_000, 500_000])
def test_bitrates(bitrate):
    med = bus("a", "b", bitrate=bitrate)
    m = msg(0x7FF, b"\x55" * 8)
    med.submit("a", 0, m)
    (ev,) = delivered(med.advance(10_000_000))
    assert ev.t_ns == frame_length_bits(m) * 10**9 // bitrate


def test_bad_bitrate_is_config_error():
    with pytest.raises(ConfigError, match=r"can\.bitrate = 300000: expected one of 1000000, 800000"):
        CanMedium(bitrate=300_000)


@pytest.mark.parametrize("bitrate", [800_000, 10_000])
def test_a_scenario_runs_at_every_bitrate_the_medium_times(bitrate):
    # the scenario's media once allowed only four of these, refusing 800 kbit/s the medium times
    sc = scenario.load("idle")
    sc["can"]["bitrate"] = bitrate
    assert Media(resolve("axebot"), sc, seed=1).can.bit_ns == 10**9 // bitrate
    sc["can"]["bitrate"] = 300_000
    with pytest.raises(ConfigError, match="can.bitrate = 300000"):
        Media(resolve("axebot"), sc, seed=1)


def test_simultaneous_pending_lowest_id_first_and_ifs_gap():
    med = bus("a", "b", "c", "d")
    med.submit("a", 0, msg(0x300))
    med.submit("b", 0, msg(0x100))
    med.submit("c", 0, msg(0x200))
    ev = delivered(med.advance(2_000_000))
    assert [e.msg.arbitration_id for e in ev] == [0x100, 0x200, 0x300]
    for prev, nxt in zip(ev, ev[1:]):
        assert nxt.start_ns == prev.t_ns + IFS_BITS * BIT


def test_base_beats_extended_and_data_beats_remote():
    med = bus("a", "b", "c", "d")
    med.submit("a", 0, msg(0x100 << 18, ext=True))
    med.submit("b", 0, msg(0x100, remote=True, data=b""))
    med.submit("c", 0, msg(0x100))
    ev = delivered(med.advance(2_000_000))
    assert [(e.msg.is_extended_id, e.msg.is_remote_frame) for e in ev] == [(False, False), (False, True), (True, False)]


def test_frame_pending_during_busy_bus_waits_for_eof_plus_ifs():
    med = bus("a", "b")
    med.submit("a", 0, msg(0x700, b"\xaa" * 8))
    med.submit("b", 10_000, msg(0x001))      # higher priority, but the bus is busy
    ev = delivered(med.advance(2_000_000))
    assert [e.msg.arbitration_id for e in ev] == [0x700, 0x001]
    assert ev[1].start_ns == ev[0].t_ns + 3 * BIT


def test_tx_buffers_priority_vs_fifo():
    for order, expected in (("priority", [0x100, 0x050, 0x200, 0x300]), ("fifo", [0x300, 0x100, 0x200, 0x050])):
        med = CanMedium()
        med.attach("n", tx_order=order, tx_buffers=3)
        med.attach("rx")
        # 0x050 waits in the software queue until a buffer frees, then wins at once
        for can_id in (0x300, 0x100, 0x200, 0x050):
            med.submit("n", 0, msg(can_id))
        assert [e.msg.arbitration_id for e in delivered(med.advance(5_000_000))] == expected


def test_frames_spanning_windows_come_out_in_the_next_window():
    med = bus("a", "b")
    med.submit("a", 0, msg(0x10, b"\x01" * 8))
    assert med.advance(50_000) == []               # still on the wire
    ev = med.advance(1_000_000)
    assert delivered(ev) and delivered(ev)[0].t_ns > 50_000
    with pytest.raises(ValueError):
        med.submit("a", 10, msg(0x10))             # earlier than now


def test_windowed_equals_one_shot():
    faults = {"bit_error_rate": 2e-3, "receiver_error_rate": {"b": 2e-3, "c": 5e-4},
              "receiver_flips": [{"node": "c", "bit": 30, "at_ms": 3}, {"node": "a", "bit": 100, "at_ms": 7.5}]}

    def run(windows):
        med = bus("a", "b", "c", seed=3, faults=faults)
        out, t = [], 0
        for k in range(200):
            med.submit("abc"[k % 3], t, msg(0x100 + k % 7, bytes([k % 256] * (k % 9))))
            t_next = t + 97_000
            while t < t_next:
                step = min(windows, t_next - t)
                out += med.advance(t + step)
                t += step
        out += med.advance(t + 10_000_000)
        return [(type(e).__name__, e.t_ns, getattr(e, "node", getattr(e, "sender", "")), getattr(e, "receivers", ()),
                 getattr(e, "detector", ""), getattr(e, "kind", ""), getattr(e, "rec", 0)) for e in out]
    one_shot = run(1_000_000)
    assert sum(e[0] == "ErrorFrame" and e[4] in ("b", "c") for e in one_shot) > 5   # receivers' errors happen
    assert one_shot == run(13_000) == run(250)


def test_same_seed_same_events():
    def run(seed):
        med = bus("a", "b", seed=seed, faults={"bit_error_rate": 1e-3, "receiver_error_rate": {"b": 1e-3}})
        for k in range(100):
            med.submit("a", k * 200_000, msg(0x100, b"\x12" * 8))
        return [(type(e).__name__, e.t_ns, getattr(e, "detector", "")) for e in med.advance(30_000_000)]
    assert run(1) == run(1)
    assert run(1) != run(2)


def test_identical_frame_from_two_nodes_succeeds_once():
    med = bus("a", "b", "c")
    med.submit("a", 0, msg(0x55, b"\x01"))
    med.submit("b", 0, msg(0x55, b"\x01"))
    ev = med.advance(1_000_000)
    assert len(delivered(ev)) == 1
    assert sorted(e.node for e in ev if isinstance(e, TxConfirmed)) == ["a", "b"]


def test_same_id_different_data_collides():
    med = bus("a", "b", "c")
    med.submit("a", 0, msg(0x55, b"\x01"))
    med.submit("b", 0, msg(0x55, b"\x03"))
    ev = med.advance(20_000_000)
    assert any(isinstance(e, ErrorFrame) and e.kind == "bit" for e in ev)
    assert sorted(e.msg.data[0] for e in delivered(ev)) == [1, 3]


# --------------------------------------------------------------- Davis 2007 RTA
def davis_rta(msgs, bit_ns):
    """Response times per Davis, Burns, Bril, Lukkien 2007 (§5, eq. 9-14): busy period,
    every instance q in it, blocking by the longest lower-priority frame, zero jitter."""
    out = {}
    order = sorted(msgs, key=lambda m: m["id"])
    for i, m in enumerate(order):
        hp, lp = order[:i], order[i + 1:]
        block = max((k["C"] for k in lp), default=0)
        t = m["C"]
        while True:                                    # level-m busy period, eq. 12
            t_new = block + sum(math.ceil(t / k["T"]) * k["C"] for k in hp + [m])
            if t_new == t:
                break
            t = t_new
        worst = 0
        for q in range(math.ceil(t / m["T"])):         # eq. 13-14
            w = block + q * m["C"]
            while True:
                w_new = block + q * m["C"] + sum(math.ceil((w + bit_ns) / k["T"]) * k["C"] for k in hp)
                if w_new == w:
                    break
                w = w_new
            worst = max(worst, w - q * m["T"] + m["C"])
        out[m["id"]] = worst
    return out


def simulate_periodic(spec, bitrate, horizon_ns, offsets=None):
    med = CanMedium(bitrate=bitrate)
    for s in spec:
        med.attach(f"n{s['id']:x}")
    med.attach("sink")
    releases = sorted((k * s["T"] + (offsets or {}).get(s["id"], 0), s["id"])
                      for s in spec for k in range(horizon_ns // s["T"]))
    by_id = {s["id"]: s for s in spec}
    worst = {s["id"]: 0 for s in spec}
    pending = {s["id"]: [] for s in spec}
    t_window = 100_000
    t = 0
    ri = 0
    while t < horizon_ns + 10_000_000:
        while ri < len(releases) and releases[ri][0] < t + t_window:
            r, can_id = releases[ri]
            med.submit(f"n{can_id:x}", max(r, t), can.Message(arbitration_id=can_id, data=by_id[can_id]["data"],
                                                                  is_extended_id=False))
            pending[can_id].append(r)
            ri += 1
        for ev in delivered(med.advance(t + t_window)):
            r = pending[ev.msg.arbitration_id].pop(0)
            # Davis's C (and so R) includes the 3-bit IFS after EOF
            done = ev.t_ns + IFS_BITS * med.bit_ns
            worst[ev.msg.arbitration_id] = max(worst[ev.msg.arbitration_id], done - r)
        t += t_window
    return worst, med


def with_exact_c(spec, bitrate):
    bit_ns = 10**9 // bitrate
    for s in spec:
        s["C"] = frame_length_bits(can.Message(arbitration_id=s["id"], data=s["data"], is_extended_id=False),
                                   include_ifs=True) * bit_ns
    return spec, bit_ns


def test_response_times_match_davis_2007_push_through_example():
    """Davis et al. 2007 §3 example: A, B, C with equal C and T = 2.5 C, 3.5 C, 3.5 C.
    Tindell's analysis gives R_C = 3 C; the second instance of C is pushed through by
    A's third instance to 3.5 C, which only the revised (busy-period) analysis catches."""
    spec = [{"id": i, "data": b"\x55" * 8} for i in (0x11, 0x12, 0x13)]     # 112 bits each, IFS included
    spec, bit_ns = with_exact_c(spec, 125_000)
    c = spec[0]["C"]
    assert all(s["C"] == c for s in spec)
    for s, factor in zip(spec, (5, 7, 7)):
        s["T"] = factor * c // 2
    bound = davis_rta(spec, bit_ns)
    assert bound[0x13] == 7 * c // 2
    worst, _ = simulate_periodic(spec, 125_000, 70 * c)
    for can_id, r in worst.items():
        assert r <= bound[can_id] + bit_ns
    assert abs(worst[0x13] - bound[0x13]) <= bit_ns      # the pushed-through instance, measured
    assert worst[0x13] > 3 * c                           # beyond Tindell & Burns' 3 C


def test_response_times_davis_with_blocking_one_bit():
    """A 1 Mbit/s set, synchronous release except the lowest-priority frame which is
    released one bit earlier so that it blocks everyone: the bounds are met within a bit."""
    spec = [{"id": 0x100 + i, "T": T, "data": bytes([0x11 * i + 0x55] * n)}
            for i, (T, n) in enumerate([(1_000_000, 8), (2_000_000, 4), (2_500_000, 8), (5_000_000, 2),
                                        (10_000_000, 8), (20_000_000, 8)])]
    spec[-1]["data"] = bytes(8)                         # the longest frame (most stuff bits) is the lowest
    spec, bit_ns = with_exact_c(spec, 1_000_000)
    assert spec[-1]["C"] == max(s["C"] for s in spec)
    bound = davis_rta(spec, bit_ns)
    offsets = {s["id"]: BIT for s in spec[:-1]}
    worst, med = simulate_periodic(spec, 1_000_000, 40_000_000, offsets)
    for s in spec:
        assert worst[s["id"]] <= bound[s["id"]] + bit_ns
    for s in spec[:2]:      # blocked by the longest lower-priority frame, released one bit earlier
        assert abs(worst[s["id"]] - bound[s["id"]]) <= bit_ns
    busy = sum((40_000_000 // s["T"]) * s["C"] for s in spec)
    assert med.stats()["bus_load"]["since_start"] == pytest.approx(busy / med.now_ns, abs=1e-12)
