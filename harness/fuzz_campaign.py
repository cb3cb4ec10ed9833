"""The fuzz campaign: generated malformed inputs against every way into the emulator.

Each target is a function ``target(examples, ctx) -> Result``: hypothesis generates
``examples`` inputs (derandomised: the same inputs every time), each goes through the real
entry point, and anything that is not the entry point's documented refusal is recorded as
a failure with the input that caused it (not raised, so one campaign reports every
target's count). ``tests/test_fuzz_campaign.py`` runs a bounded campaign inside the suite;
``benchmarks/bench_fuzz.py`` the full one.

In-process targets go through the same functions the processes call (``axebot.cli.main``,
the scenario loader, the CAN codec and Ethernet schema, the window decoder and the
participant host, the socketcand parser, the plugin's frame check, the firmware on an
inline bus); the live targets share one ``axebot up`` run (``LiveContext``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import can
import msgpack
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from nodes.contract import can_frames as codec

WALL_BOUND_S = 20.0      # one input that takes longer than this is a hang
# inputs per target in the suite's bounded campaign; the benchmark scales them
IN_PROCESS = {"cli": 800, "scenario": 300, "codec": 1000, "envelope": 300, "socketcand": 400, "plugin_check": 600,
              "firmware": 200, "outbox": 48}
LIVE = {"zenoh": 150, "socketcand_live": 100, "can_live": 150}
CLI_LIVE = 150          # the CLI pointed at the live run
ROBOT_IDS = sorted({m.frame_id for m in codec.database().messages})
HOSTILE_IDS = sorted(set(ROBOT_IDS) | {i + 1 for i in ROBOT_IDS} | {i - 1 for i in ROBOT_IDS if i} | {0x000, 0x7FF})


@dataclass
class Result:
    target: str
    count: int = 0
    failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    notes: dict[str, Any] = field(default_factory=dict)

    def fail(self, what: str, err: BaseException | None = None) -> None:
        detail = "" if err is None else "\n" + "".join(traceback.format_exception(err))[-1500:]
        self.failures.append(f"{self.target}: {what}{detail}")


def _settings(examples: int):
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    phases=[Phase.generate], suppress_health_check=list(HealthCheck))


def campaign(name: str, examples: int, strategy, body: Callable[[Any, Result], int]) -> Result:
    """Run ``body(input, result)`` on ``examples`` generated inputs; ``body`` returns how
    many inputs it sent (a batch counts each message)."""
    result = Result(name)
    start = time.monotonic()

    @_settings(examples)
    @given(strategy)
    def run(value):
        t0 = time.monotonic()
        try:
            result.count += body(value, result)
        except Exception as err:                   # not the entry point's refusal: a finding
            result.fail(f"input {value!r:.300}", err)
        if time.monotonic() - t0 > WALL_BOUND_S:
            result.fail(f"input {value!r:.300} took {time.monotonic() - t0:.1f} s (a hang)")

    run()
    result.wall_s = time.monotonic() - start
    return result


# --------------------------------------------------------------- building blocks
hostile_text = st.one_of(st.text(max_size=40), st.sampled_from(
    ["", "nan", "inf", "-inf", "-1", "0", "1e400", "1e-400", "0x10", "1_0", "--", "-", "\x00", "\u203a", ">", "<",
     "../../etc/passwd", "a" * 300, "2**70", "None", "[]", "{}", "1,2", "1,2,3", "1,nan,1", "0.5,0.5,0.5"]))
hostile_bytes = st.one_of(st.binary(max_size=400), st.sampled_from(
    [b"", b"\xc1", b"\xff" * 64, b"\x00" * 64, b"\x80\x81", msgpack.packb(None), msgpack.packb([]),
     msgpack.packb({"kind": "unplug"}), msgpack.packb({"cmd": "goal"}),
     msgpack.packb({"cmd": "goal", "x_m": float("nan"), "y_m": 0, "theta_rad": 0})]))
msgpack_trees = st.recursive(
    st.none() | st.booleans() | st.integers(-2 ** 63, 2 ** 64 - 1) | st.floats() | st.text(max_size=12)
    | st.binary(max_size=12),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=8), inner, max_size=5),
    max_leaves=16)
hostile_payloads = st.one_of(hostile_bytes, msgpack_trees.map(lambda v: msgpack.packb(v, use_bin_type=True)))


def hostile_frame_fields():
    """A CAN frame as a tool could write it: the robot's IDs and their neighbours, any length."""
    return st.tuples(st.sampled_from(HOSTILE_IDS), st.binary(max_size=8))


# ------------------------------------------------------------------- CLI (in-process)
TOML_PIECES = ["include = 42", 'include = ["idle.toml", true]', "[run]\nseed = -1", "[run]\nquantum_ms = 1",
               "[psoc]\nlimits = 3", "[psoc.limits]\nkp = [5, 1]", "mission = 5", "[[mission]]\nat_s = -1\nstop = true",
               '[[mission]]\nat_s = 0.001\ngoal = "x"', "[[mission]]\nat_s = 1e300\ngoal = [1, 2, 3]",
               "[psoc.tasks.kinematic]\ncost_us = 1e300", "[psoc.kernel]\nsram_bytes = 1180591620717411303424",
               "[plant.body]\nmass = {value = -1, unit = \"kg\", source = \"x\"}", "[can]\nbitrate = 0",
               "[ethernet]\nloss = 2", "[mbed]\nheartbeat_ms = 0", "[run]\non_node_loss = \"maybe\"",
               "name = 3", "[[task]]\nname = \"a\"\nperiod_ms = 0.000001\npriority = 1\ncost_us = 1",
               "[kernel]\ntick_hz = 0", "[[task]]\nname = \"a\"\nperiod_ms = 10\npriority = 99\ncost_us = 1",
               "[[task]]\nname = \"a\"\nperiod_ms = 10\npriority = 1\ncost_us = 1e12", "\x00", "[", "a = = 1"]
hostile_toml = st.one_of(
    st.lists(st.sampled_from(TOML_PIECES), min_size=1, max_size=4).map(lambda ps: "\n".join(ps).encode()),
    st.lists(st.sampled_from(TOML_PIECES), min_size=1, max_size=3).map(
        lambda ps: ('include = ["idle.toml"]\n' + "\n".join(ps)).encode()),
    st.text(max_size=200).map(str.encode), st.binary(max_size=200))


def _trace_bytes():
    event = st.tuples(st.one_of(st.integers(-5, 10 ** 12), st.text(max_size=3), st.booleans(), st.none()),
                      st.sampled_from(["task_create", "task_state", "pin", "mark", "isr", 3, None]),
                      st.sampled_from(["a", "b", "psoc.led", 1]), st.sampled_from(["running", "blocked", 1, None]))
    header = st.sampled_from([{"kernel": {"tick_hz": 1000}, "tasks": {"a": {"priority": 1, "period_ns": None}}},
                              {}, {"kernel": 3}, [], None])
    packed = st.tuples(header, st.lists(event, max_size=12)).map(
        lambda hv: msgpack.packb(hv[0]) + b"".join(msgpack.packb(list(e)) for e in hv[1]))
    return st.one_of(packed, packed.flatmap(lambda b: st.integers(0, len(b)).map(lambda n: b[:n])), hostile_bytes)


def _argv_strategy(tmp: Path, live_run: Path | None):
    """One command line per example: every command of ``axebot``, with hostile values and files."""
    val = hostile_text
    run_dir = st.sampled_from([str(tmp / "no-such-run"), str(tmp / "broken-run")]
                              + ([str(live_run)] if live_run else []))
    file_arg = st.tuples(st.sampled_from(["toml", "trace", "bytes"]), st.one_of(hostile_toml, _trace_bytes()))
    duration = st.sampled_from(["nan", "inf", "-1", "0", "x", "1e400", "0.02", "-0", "1e-12"])
    return st.one_of(
        st.tuples(st.just("goal"), val, val, val, run_dir).map(lambda a: [a[0], a[1], a[2], a[3], "--run-dir", a[4]]),
        st.tuples(st.just("status"), run_dir, st.booleans()).map(
            lambda a: ["status", "--run-dir", a[1]] + (["--json"] if a[2] else [])),
        st.tuples(st.just("trace"), file_arg, st.sampled_from(["perfetto", "vcd", "png", "csv"]),
                  st.sampled_from([None, "0:10", "10:0", "x:y", "nan:inf", "-5:5"])).map(
            lambda a: ["trace", ("file", a[1]), "--format", a[2]] + (["--window", a[3]] if a[3] else [])),
        st.tuples(st.just("schedule"), file_arg, st.sampled_from([None, "nan", "-1", "0.001", "1e400", "0"])).map(
            lambda a: ["schedule", ("file", a[1]), "--json"] + (["--duration", a[2]] if a[2] else [])),
        st.tuples(st.just("plant"), val, st.sampled_from(["nan", "inf", "-1", "0", "1e400", "0.01", "x"]),
                  st.sampled_from([None, "idle", "nope", "../x"])).map(
            lambda a: ["plant", "--duty", a[1], "--duration", a[2], "--json"]
            + (["--scenario", a[3]] if a[3] else [])),
        st.tuples(st.just("can"), val, st.sampled_from([None, "0", "-1", "1e3", "x", "2000000000"]),
                  st.booleans()).map(
            lambda a: ["can", "timing", a[1]] + (["--bitrate", a[2]] if a[2] else []) + (["--extended"] if a[3] else [])),
        st.tuples(st.just("can"), val, st.lists(val, max_size=3), run_dir).map(
            lambda a: ["can", "fault", a[1], *a[2], "--run-dir", a[3]]),
        st.tuples(st.just("up"), file_arg, duration, st.sampled_from(["1", "max", "0", "-1", "nan", "x", "inf"]),
                  st.sampled_from([None, "-1", "x", "99999999999999999999"])).map(
            lambda a: ["up", "--inline", "--scenario", ("file", a[1]), "--duration", a[2], "--speed", a[3],
                       "--run-dir", ("dir",)] + (["--seed", a[4]] if a[4] else [])),
        st.tuples(st.just("replay"), st.sampled_from(["scenario.json", "hub_stats.json", "inputs.jsonl"]),
                  hostile_bytes).map(lambda a: ["replay", ("replay", a[1], a[2]), "--inline", "--speed", "max",
                                                "--run-dir", ("dir",)]),
        st.tuples(st.just("prepare"), file_arg, val, val).map(
            lambda a: ["prepare", "--scenario", ("file", a[1]), "--run-dir", ("dir",), "--run-id", a[2],
                       "--router", a[3], "--socketcand-port", "0"]),
        st.lists(val, max_size=4),                               # no command, or an unknown one
    )


REPLAY_BASE = {"scenario.json": json.dumps({"name": "idle", "include": []}).encode(),
               "hub_stats.json": json.dumps({"t_virtual_s": 0.02}).encode(), "inputs.jsonl": b""}


def _materialise(argv: list, tmp: Path, n: int) -> list[str]:
    out = []
    for a in argv:
        if isinstance(a, tuple) and a[0] == "file":
            kind, data = a[1]
            path = tmp / f"in{n}.{ {'toml': 'toml', 'trace': 'msgpack', 'bytes': 'bin'}[kind] }"
            path.write_bytes(data)
            out.append(str(path))
        elif isinstance(a, tuple) and a[0] == "dir":
            out.append(str(tmp / f"out{n}"))
        elif isinstance(a, tuple) and a[0] == "replay":
            run = tmp / f"replay{n}"
            run.mkdir()
            for name, data in REPLAY_BASE.items():
                (run / name).write_bytes(a[2] if name == a[1] else data)
            out.append(str(run))
        else:
            out.append(str(a))
    return out


def cli_target(examples: int, tmp: Path, live_run: Path | None = None) -> Result:
    """Every command's arguments and input files through ``axebot.cli.main``, as the
    installed ``axebot`` runs it. With AXEBOT_DEBUG=1 an unforeseen exception is raised
    instead of becoming the one-line "internal error" (exit 70): a traceback is a finding.
    Allowed: exit 0, exit 1-3 with one line per error on stderr, argparse's exit 2."""
    from axebot import cli

    (tmp / "broken-run").mkdir(parents=True, exist_ok=True)
    (tmp / "broken-run" / "run.json").write_bytes(b'{"state": "running", "router": 5}')
    counter = [0]

    def body(argv, result: Result) -> int:
        counter[0] += 1
        args = _materialise(argv, tmp, counter[0])
        err = io.StringIO()
        os.environ["AXEBOT_DEBUG"] = "1"
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = cli.main(args)
                except SystemExit as exit_:          # argparse's refusal
                    code = exit_.code if isinstance(exit_.code, int) else 2
        finally:
            os.environ.pop("AXEBOT_DEBUG", None)
        text = err.getvalue()
        codes = result.notes.setdefault("exit_codes", {})
        key = f"{args[0] if args and args[0] in cli.COMMANDS else '(no command)'} exit {code}"
        codes[key] = codes.get(key, 0) + 1
        if "Traceback" in text or code not in (0, 1, 2, 3):
            result.fail(f"axebot {' '.join(args)!r:.300}: exit {code}, stderr {text[-600:]!r}")
        return 1

    return campaign("cli", examples, _argv_strategy(tmp, live_run), body)


# --------------------------------------------------------------- scenario files
def scenario_target(examples: int, tmp: Path) -> Result:
    """Scenario files through the loader and every model's check (what ``axebot up`` does
    before any process starts): only the one-line UserError may come out. Half the inputs are
    texts, half the built-in ``point`` with one key replaced by a hostile value."""
    import copy

    from network import scenario as scenarios
    from network.errors import UserError
    from axebot.run_setup import check_scenario_at_the_edge

    base = scenarios.load("point")
    paths = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, path + (k,))
        else:
            paths.append(path)
    walk(base, ())
    hostile_value = st.sampled_from([None, -1, 0, 1e300, float("nan"), float("inf"), "x", [], [[1, 2]], {}, 2 ** 70,
                                     -2 ** 70, True, [1, 2, 3, 4], {"value": "x"}, 1e-300, [None]])
    mutated = st.tuples(st.sampled_from(paths), hostile_value)
    counter = [0]

    def body(value, result: Result) -> int:
        try:
            if isinstance(value, bytes):
                counter[0] += 1
                path = tmp / f"scenario{counter[0]}.toml"
                path.write_bytes(value)
                check_scenario_at_the_edge(scenarios.load(str(path)))
            else:
                keys, new = value
                sc = copy.deepcopy(base)
                node = sc
                for k in keys[:-1]:
                    node = node[k]
                node[keys[-1]] = new
                check_scenario_at_the_edge(sc)
        except UserError:
            pass
        return 1

    return campaign("scenario", examples, st.one_of(hostile_toml, mutated), body)


# ---------------------------------------------------- codec, schema, window protocol
def codec_target(examples: int) -> Result:
    """The decoders every node runs on what arrives: CAN frames (DBC), Ethernet messages
    (schema), grants and dones (window protocol). Each raises only its own refusal."""
    from nodes.contract import ethernet as schema
    from network.window import ProtocolError, decode_done, decode_grant

    frames = st.tuples(st.sampled_from(HOSTILE_IDS), st.integers(0, 8), st.binary(max_size=8),
                       st.booleans(), st.booleans())
    strategy = st.one_of(frames.map(lambda f: ("can", f)), hostile_payloads.map(lambda p: ("eth", p)),
                         hostile_payloads.map(lambda p: ("grant", p)), hostile_payloads.map(lambda p: ("done", p)))

    def body(value, result: Result) -> int:
        kind, data = value
        if kind == "can":
            can_id, dlc, payload, extended, remote = data
            msg = can.Message(arbitration_id=can_id, dlc=dlc, data=payload, is_extended_id=extended,
                              is_remote_frame=remote)
            try:
                codec.decode(msg)
            except codec.FrameError:
                pass
        elif kind == "eth":
            try:
                schema.decode(data)
            except schema.SchemaError:
                pass
        else:
            try:
                (decode_grant if kind == "grant" else decode_done)(data)
            except ProtocolError:
                pass
        return 1

    return campaign("codec", examples, strategy, body)


def envelope_target(examples: int, tmp: Path) -> Result:
    """Hostile grants into every node's host, as ``network/node_process.py`` hands them over:
    bytes that are not a grant, and grants whose envelopes are malformed or carry hostile
    CAN frames and Ethernet messages. No participant may fail its window; each drop is counted."""
    import shutil

    from network import scenario as scenarios
    from network.host import ParticipantHost
    from axebot.networks import resolve
    from network.topology import build_all
    from network.window import CAN, ETH, INPUT, SIGNAL, ProtocolError, decode_grant

    run_dir = tmp / "envelopes"
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True)
    hosts = {p.role: ParticipantHost(p) for p in build_all(resolve("axebot"), scenarios.load("idle"), run_dir)}
    clock = {role: 0 for role in hosts}
    seq = [0]
    int64 = st.integers(-2 ** 63, 2 ** 63 - 1)
    junk = st.one_of(st.none(), int64, st.text(max_size=6), st.binary(max_size=6), st.lists(int64, max_size=6))
    bad_envelope = st.one_of(
        st.tuples(junk, st.sampled_from([CAN, ETH, SIGNAL, INPUT, "x", 3, None]), junk).map(list),
        st.tuples(st.sampled_from([CAN, ETH, SIGNAL, INPUT]), junk).map(lambda kp: [0, kp[0], kp[1]]), junk)
    # well-formed envelopes with hostile content, only where the receiver decodes content
    eth_content = st.tuples(st.just(ETH), hostile_payloads.map(lambda b: ["mbed", "netpc", b]))
    can_content = st.tuples(st.just(CAN), st.tuples(st.sampled_from(HOSTILE_IDS), st.binary(max_size=8)).map(
        lambda f: [f[0], False, False, len(f[1]), f[1]]))
    strategy = st.tuples(st.sampled_from(sorted(hosts)), hostile_payloads, st.lists(bad_envelope, max_size=4),
                         st.lists(st.one_of(eth_content, can_content), max_size=3))

    def body(value, result: Result) -> int:
        role, raw, bad, good_shape = value
        host = hosts[role]
        sent = 1
        try:
            decode_grant(raw)           # a real grant from hostile bytes would be a finding of its own
        except ProtocolError:
            pass
        t = clock[role]
        inbox = [[t, *content] for content in good_shape if role in ("mbed", "netpc")]
        seq[0] += 1
        # the window is as the hub would grant it, so a mismatch is the envelopes' doing
        # mbed and NetPC get 1 ms, to take what they were sent; the others an empty window
        end = t + (1_000_000 if inbox else 0)
        grant = decode_grant(msgpack.packb([seq[0], t, end, [*bad, *inbox], False]))
        before = host.participant.malformed.total
        done = host.handle(grant)
        sent += len(bad) + len(inbox)
        if done.error:
            result.fail(f"{role} failed its window on {value!r:.300}: {done.error}")
        wrong = sum(1 for e in bad if not (isinstance(e, list) and len(e) == 3 and isinstance(e[0], int)
                                           and e[0] == t and isinstance(e[1], str)))
        if host.participant.malformed.total - before < wrong:
            result.fail(f"{role}: {wrong} malformed envelopes, {host.participant.malformed.total - before} counted")
        clock[role] = max(t, done.reached_ns)
        return sent

    try:
        result = campaign("envelopes", examples, strategy, body)
        result.notes["malformed_counted"] = {r: h.participant.malformed.status()["by_kind"] for r, h in hosts.items()}
    finally:
        for host in hosts.values():
            host.close()
    return result


# ------------------------------------------------------------ a node's own answer
OUTBOX_WINDOW = 40           # the hostile item goes into this window's answer
OUTBOX_RUN_S = 0.6
NODE_ROLES = ("plant", "psoc", "mbed", "netpc")
_times = st.one_of(st.integers(-2 ** 62, 2 ** 62), st.text(max_size=3), st.none(), st.floats(allow_nan=True),
                   st.just(0), st.booleans())
_kinds = st.one_of(st.sampled_from(["can", "eth", "sig", "in", "re", "xx", ""]), st.integers(), st.none())
_leaves = st.one_of(st.integers(-2 ** 40, 2 ** 40), st.binary(max_size=10), st.text(max_size=4), st.booleans(),
                    st.none(), st.floats(allow_nan=False))
_payloads = st.recursive(_leaves, lambda inner: st.lists(inner, max_size=6), max_leaves=12)


def hostile_outbox_items():
    from network.window import Envelope
    return st.builds(Envelope, _times, _kinds, _payloads)


def with_hostile_answer(role: str, item, run_dir: Path):
    """An inline ``point`` run whose ``role`` answers window OUTBOX_WINDOW in sequence, well
    formed, with ``item`` added to its outbox: what a session holding that node's own
    credential can send the hub. The conductor checking it is the distributed hub's."""
    from axebot.inline import InlineRun
    from network import scenario as scenarios
    from network.window import Step

    run = InlineRun(scenarios.load("point"), run_dir, OUTBOX_RUN_S)
    node = run.participants[role]
    advance, windows = node.advance, [0]

    def hostile_advance(t_start_ns, t_end_ns, inbox):
        step = advance(t_start_ns, t_end_ns, inbox)
        windows[0] += 1
        if windows[0] == OUTBOX_WINDOW:
            return Step([*step.outbox, item], step.reached_ns, step.lookahead_ns, step.sample_ns)
        return step

    node.advance = hostile_advance
    return run


def outbox_target(examples: int, tmp: Path) -> Result:
    """Every node kind's own answer, in sequence and well formed, with one hostile outbox
    item (random times, kinds and nested payloads). Pass if nothing raises inside the hub:
    a node (PSoC, mbed, NetPC) that breaks the protocol is unplugged and the run reaches its
    end; the plant, the world, breaking it ends the run named (``ParticipantFailed``); an
    item the protocol admits goes through."""
    from network.conductor import ParticipantFailed

    strategy = st.tuples(st.sampled_from(NODE_ROLES), hostile_outbox_items())
    runs = [0]

    def admitted(item) -> bool:
        return isinstance(item.t_ns, int) and not isinstance(item.t_ns, bool) and item.t_ns >= 0

    def body(value, result: Result) -> int:
        role, item = value
        runs[0] += 1
        run = with_hostile_answer(role, item, tmp / "outbox" / str(runs[0]))
        try:
            stats = run.run()
        except ParticipantFailed as err:
            if role != "plant" or not str(err).startswith("plant: broke the time protocol"):
                result.fail(f"{role} answered {item!r:.200}: the run failed: {err}")
            return 1
        lost = run.conductor.lost
        if set(lost) - {role}:
            result.fail(f"{role} answered {item!r:.200}: {sorted(lost)} lost")
        if role not in lost and not admitted(item):
            result.fail(f"{role}'s item {item!r:.200} breaks the protocol but was let through")
        if abs(stats["t_virtual_s"] - OUTBOX_RUN_S) > 1e-9:
            result.fail(f"{role} answered {item!r:.200}: the run stopped at {stats['t_virtual_s']} s")
        result.notes[f"{role}_unplugged"] = result.notes.get(f"{role}_unplugged", 0) + (role in lost)
        return 1

    return campaign("outbox", examples, strategy, body)


# ---------------------------------------------------------------- socketcand parser
FRAMING_OK = set(range(0x20, 0x7F)) - {ord("<"), ord(">")}


def _framed(out: bytes) -> bool:
    i = 0
    while i < len(out):
        if not out.startswith(b"< ", i):
            return False
        end = out.find(b" >", i + 2)
        if end == -1 or not all(b in FRAMING_OK for b in out[i + 2:end]):
            return False
        i = end + 2
    return True


def socketcand_target(examples: int) -> Result:
    """The socketcand endpoint's input parser (``_handle_input``, the code its server thread
    runs on every read) on token soups and raw bytes, in and out of rawmode: the replies stay
    whole ``< ... >`` ASCII and every frame it accepts is one a controller could send."""
    from network.can.plugin import check_sendable
    from network.can.socketcand import SocketcandServer, _Client

    # not started: the parser alone; opened for writing, so every send reaches it
    server = SocketcandServer(channel="can0", write_token="fuzz")
    tokens = st.sampled_from([b"<", b">", b" ", b"send", b"open", b"can0", b"rawmode", b"echo", b"800", b"7FF", b"123",
                              b"12345678", b"1", b"8", b"9", b"00", b"ff", b"\xff", b"\xe2\x80\xba", b"1_0", b"-1",
                              b"\x00", b"\r\n", b"<<", b">>"])
    stream = st.one_of(st.lists(tokens, max_size=40).map(b" ".join), st.binary(max_size=600))
    strategy = st.tuples(st.booleans(), st.lists(stream, min_size=1, max_size=3))

    def body(value, result: Result) -> int:
        raw, chunks = value
        client = _Client(sock=None)
        if raw:
            server._handle_input(client, b"< open can0 fuzz >< rawmode >")
            client.out.clear()
        for chunk in chunks:
            server._handle_input(client, chunk)
        if not _framed(bytes(client.out)):
            result.fail(f"replies lost their framing: {bytes(client.out)[:200]!r} for {chunks!r:.200}")
        for frame in server.drain_tool_frames():
            try:
                check_sendable(frame)
            except can.CanOperationError as err:
                result.fail(f"accepted a frame no controller could send ({err}) from {chunks!r:.200}")
        return len(chunks)

    return campaign("socketcand", examples, strategy, body)


def plugin_check_target(examples: int) -> Result:
    """The python-can ``axebot`` interface's frame check (what ``AxebotBus.send`` runs before
    anything leaves): every frame no controller could send raises can.CanOperationError,
    every one it could passes."""
    from network.can.plugin import check_sendable

    strategy = st.tuples(st.integers(-2, 0x3FFFFFFF), st.booleans(), st.integers(-1, 70), st.binary(max_size=70),
                         st.booleans(), st.booleans(), st.booleans())

    def body(value, result: Result) -> int:
        can_id, extended, dlc, data, remote, error, fd = value
        msg = can.Message(arbitration_id=can_id, is_extended_id=extended, dlc=dlc, data=data, is_remote_frame=remote,
                          is_error_frame=error, is_fd=fd)
        valid = (not error and not remote and not fd and 0 <= can_id <= (0x1FFFFFFF if extended else 0x7FF)
                 and len(msg.data) <= 8 and msg.dlc == len(msg.data))
        try:
            check_sendable(msg)
            if not valid:
                result.fail(f"accepted an invalid frame {value!r}")
        except can.CanOperationError:
            if valid:
                result.fail(f"refused a valid frame {value!r}")
        return 1

    return campaign("plugin_check", examples, strategy, body)


# ------------------------------------------------------------ firmware, through the bus
def firmware_target(examples: int, tmp: Path) -> Result:
    """Bursts of hostile frames with the robot's IDs (and their neighbours), any length, at
    any rate, from a tool on the bus of an inline ``point`` network: each frame crosses the
    CAN medium, the PSoC's controller and RX FIFO and reaches the firmware's driver. Every
    frame is either taken (a valid mbed frame inside ``[psoc.limits]``), counted as an RX
    error, rejected as a command, or lost to a FIFO overrun; the robot's command stays inside
    the limits, and no wheel passes the firmware's limit."""
    import copy
    import csv

    from network import scenario as scenarios
    from axebot.inline import InlineRun
    from nodes.psoc.drivers.can_link import MBED

    sc = copy.deepcopy(scenarios.load("point"))
    run = InlineRun(sc, tmp / "firmware", None)
    conductor, media = run.conductor, run.media
    fw = run.participants["psoc"].firmware
    controller = run.participants["psoc"].can_controller
    limits = fw.cfg.limits
    from_mbed = codec.frames_sent_by(MBED)
    pending: list[can.Message] = []
    conductor.config.end_ns = 1 << 60
    submitted_ns = [0]

    def submit(t_ns: int) -> None:        # where the hub puts socketcand frames: the commit horizon
        if pending:
            media.submit_tool_frames(t_ns, pending[:])
            pending.clear()
            submitted_ns[0] = t_ns
    conductor.before_window.append(submit)
    strategy = st.tuples(st.lists(hostile_frame_fields(), min_size=1, max_size=24),
                         st.sampled_from([0, 1, 5, 20, 60]))     # ms of virtual time after the burst

    def classify(can_id: int, data: bytes) -> str:
        try:
            name, signals = codec.decode(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except codec.FrameError:
            return "error"
        if name not in from_mbed:
            return "error"
        return "rejected" if limits.violation(name, signals) is not None else "taken"

    def advance(ms: int) -> None:
        while pending:
            conductor.step()
        # 24 frames of 8 bytes take 3.2 ms of bus time; then one kinematic period polls them
        target = submitted_ns[0] + 4_000_000 + fw.cfg.t_c_ns + ms * 1_000_000
        while conductor.t_ns < target:
            conductor.step()

    def body(value, result: Result) -> int:
        frames, settle_ms = value
        before = (fw.can.rx_errors, sum(fw.state.rejected_commands.values()), controller.rx_overruns)
        pending.extend(can.Message(arbitration_id=i, data=d, is_extended_id=False) for i, d in frames)
        advance(settle_ms)
        errors = fw.can.rx_errors - before[0]
        rejected = sum(fw.state.rejected_commands.values()) - before[1]
        overruns = controller.rx_overruns - before[2]
        kinds = [classify(i, d) for i, d in frames]
        want_errors, want_rejected = kinds.count("error"), kinds.count("rejected")
        if overruns == 0 and (errors, rejected) != (want_errors, want_rejected):
            result.fail(f"{len(frames)} frames: {errors} RX errors and {rejected} rejections counted, "
                        f"expected {want_errors} and {want_rejected}")
        if overruns and not (errors <= want_errors and rejected <= want_rejected
                             and errors + rejected + overruns >= want_errors + want_rejected):
            result.fail(f"with {overruns} overruns: {errors} errors, {rejected} rejections for {kinds}")
        for i, key in enumerate(("goal_x_m", "goal_y_m", "goal_theta_rad")):
            low, high = limits.ranges[key]
            if not low <= fw.state.goal[i] <= high:
                result.fail(f"goal {fw.state.goal} outside {key}")
        return len(frames)

    try:
        result = campaign("firmware_can", examples, strategy, body)
    finally:
        run.close()
    with open(tmp / "firmware" / "ground_truth.csv") as f:
        rows = list(csv.DictReader(f))
    fastest = max(abs(float(r[f"wheel{i}_radps"])) for r in rows for i in (1, 2, 3))
    if fastest > fw.cfg.wheel_limit_radps:
        result.fail(f"a wheel at {fastest:.2f} rad/s, above the firmware's {fw.cfg.wheel_limit_radps}")
    result.notes.update(virtual_s=conductor.t_ns / 1e9, rx_errors=fw.can.rx_errors,
                        rejected=dict(fw.state.rejected_commands), overruns=controller.rx_overruns,
                        fastest_wheel_radps=round(fastest, 3))
    return result


# ------------------------------------------------------------------ the live run
class LiveContext:
    """One live run the live targets share, with a Zenoh session per credential."""

    def __init__(self, run) -> None:
        import zenoh

        from network import access, zenoh_config
        self.run = run
        info = run.info()
        self.prefix, self.router, self.pids = info["key_prefix"], info["router"], info["pids"]
        self.socketcand = (info["socketcand"]["host"], info["socketcand"]["port"])
        self.sessions = {who: zenoh.open(zenoh_config.client_config(self.router, access.credential(run.run_dir, who)))
                         for who in ("tools", "plant", "psoc", "mbed", "netpc")}
        # a node's credential holds its seal key too: what such a holder sends can be sealed
        self.seals = {who: access.seal(run.run_dir, who) for who in ("plant", "psoc", "mbed", "netpc")}

    def close(self) -> None:
        for session in self.sessions.values():
            session.close()


def zenoh_target(examples: int, ctx: LiveContext) -> Result:
    """Every key the run's credentials allow, with hostile payloads: each node's own ``done``
    (with that node's credential, sealed with its key or not) and, with the tools' credential, queries to every
    ``status``, ``netpc/input`` and ``hub/can/fault``. Each example is a batch sent at once;
    every query must get a JSON object back."""
    roles = ("hub", "plant", "psoc", "mbed", "netpc")
    keys = [("put", r) for r in ("plant", "psoc", "mbed", "netpc")] + [("status", r) for r in roles] \
        + [("get", "netpc/input"), ("get", "hub/can/fault")]
    strategy = st.lists(st.tuples(st.sampled_from(keys), hostile_payloads, st.booleans()), min_size=1, max_size=12)
    tools = ctx.sessions["tools"]

    def body(batch, result: Result) -> int:
        from network.seal import DONE
        pending = []
        for (how, where), payload, sealed in batch:
            if how == "put":
                ctx.sessions[where].put(f"{ctx.prefix}/{where}/done",
                                        ctx.seals[where].close(DONE, payload) if sealed else payload)
            else:
                key = f"{ctx.prefix}/{where}/status" if how == "status" else f"{ctx.prefix}/{where}"
                pending.append((key, tools.get(key, payload=payload, timeout=10)))
        for key, replies in pending:
            got = [r for r in replies]
            if not got:
                result.fail(f"no answer on {key}")
            for reply in got:
                if reply.ok is None:
                    result.fail(f"{key}: error reply {reply.err.payload.to_bytes()[:200]!r}")
                    continue
                if not isinstance(json.loads(reply.ok.payload.to_bytes()), dict):
                    result.fail(f"{key}: answer is not a JSON object")
        return len(batch)

    return campaign("zenoh_keys", examples, strategy, body)


def socketcand_live_target(examples: int, ctx: LiveContext) -> Result:
    """Hostile byte streams to the live run's socketcand port, each on its own connection:
    the replies keep their framing and the endpoint goes on serving."""
    strategy = st.one_of(st.binary(min_size=1, max_size=2000),
                         st.lists(st.sampled_from([b"< open can0 >", b"< rawmode >", b"< send 7FF 1 01 >",
                                                   b"< send 800 1 00 >", b"< send 10 9 00 >", b"\xff", b"<",
                                                   b"< echo", b" >", b"\x00" * 300]), min_size=1, max_size=30).map(
                             b"".join))

    def body(data: bytes, result: Result) -> int:
        with socket.create_connection(ctx.socketcand, timeout=10) as sock:
            got = b""
            while b"< hi >" not in got:
                chunk = sock.recv(4096)
                if not chunk:
                    raise ConnectionError("closed before < hi >")
                got += chunk
            sock.sendall(data + b">< echo >")
            got = b""
            deadline = time.monotonic() + 10
            while b"< echo >" not in got:
                if time.monotonic() > deadline:
                    result.fail(f"no echo after {data[:100]!r}")
                    break
                chunk = sock.recv(65536)
                if not chunk:
                    result.fail(f"connection closed after {data[:100]!r}")
                    break
                got += chunk
            replies = got[:got.find(b"< echo >")]
            frames_and_replies = b"".join(p for p in replies.split(b"< frame ") if p)   # bus frames may interleave
            if b"\xff" in frames_and_replies or any(b > 0x7E for b in replies):
                result.fail(f"non-ASCII in replies to {data[:100]!r}")
        return 1

    return campaign("socketcand_live", examples, strategy, body)


def can_live_target(examples: int, ctx: LiveContext) -> Result:
    """Through the python-can ``axebot`` interface on the live run: invalid frames must raise
    can.CanOperationError on ``send``; valid frames with the robot's IDs and hostile payloads
    reach the firmware through the bus, where it counts and rejects them."""
    from network.can.plugin import AxebotBus

    bus = AxebotBus(channel=str(ctx.run.run_dir))
    invalid = st.one_of(
        st.integers(0x800, 0x7FFFFFFF).map(lambda i: can.Message(arbitration_id=i, is_extended_id=False, data=b"\x01")),
        st.integers(0x20000000, 0x7FFFFFFF).map(lambda i: can.Message(arbitration_id=i, is_extended_id=True)),
        st.tuples(st.integers(0, 8), st.binary(max_size=8)).filter(lambda t: t[0] != len(t[1])).map(
            lambda t: can.Message(arbitration_id=0x10, dlc=t[0], data=t[1], is_extended_id=False)),
        st.binary(min_size=9, max_size=64).map(lambda d: can.Message(arbitration_id=0x10, data=d, is_extended_id=False,
                                                                     dlc=len(d))),
        st.just(can.Message(arbitration_id=0x10, is_error_frame=True)),
        st.just(can.Message(arbitration_id=0x10, is_remote_frame=True, dlc=1)))
    valid = hostile_frame_fields().map(lambda f: can.Message(arbitration_id=f[0], data=f[1], is_extended_id=False))
    strategy = st.lists(st.tuples(st.booleans(), st.one_of(invalid, valid)), min_size=1, max_size=10)
    sent_valid = [0]

    def body(batch, result: Result) -> int:
        for _, msg in batch:
            should_fail = not (not msg.is_error_frame and not msg.is_remote_frame and msg.dlc == len(msg.data) <= 8
                               and msg.arbitration_id <= 0x7FF)
            try:
                bus.send(msg)
                if should_fail:
                    result.fail(f"send accepted {msg}")
                sent_valid[0] += 1
            except can.CanOperationError:
                if not should_fail:
                    result.fail(f"send refused a valid frame {msg}")
        return len(batch)

    try:
        result = campaign("python_can", examples, strategy, body)
    finally:
        bus.shutdown()
    result.notes["valid_frames_sent"] = sent_valid[0]
    return result


def live_health(ctx: LiveContext, before: dict) -> list[str]:
    """0 dead runs: every process alive, virtual time moving, every node answering status."""
    from harness.live_run import pid_alive

    problems = [f"{role} (pid {pid}) died" for role, pid in ctx.pids.items() if not pid_alive(pid)]
    try:
        ctx.run.wait_virtual(0.2, timeout=60)
        status = ctx.run.status()
    except AssertionError as err:
        return problems + [f"the run is dead: {err}"]
    problems += [f"{r} not alive in status" for r, node in status["nodes"].items() if not node.get("alive")]
    if not status["t_virtual_s"] > before["t_virtual_s"]:
        problems.append("virtual time did not move on")
    return problems

