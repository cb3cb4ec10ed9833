"""The seam every emulated device sits behind: a node type is a Participant subclass.

A participant is a deterministic model that advances in windows of virtual time.
It never reads the wall clock and never talks to another participant directly:
everything it sends leaves through ``advance``'s return value and reaches its
receivers through the hub's media models, as the network description wires them.

The class attributes are what the backplane needs to know of a node type, without
building one: whether it is the passive participant (the world, answering reads),
whether it stops before reads of that world, what its outputs become when it is lost,
and which scenario tables it reads. ``docs/extending.md`` walks through writing one.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from functools import cached_property
from pathlib import Path
from typing import Any, ClassVar

from network.errors import UserError
from network.malformed import MalformedCount
from network.window import REPLY, Envelope, Step


class Participant(ABC):
    """A node of the network (see the module doc). Built as ``cls(scenario=, run_dir=)``:
    ``scenario`` is the scenario as this node sees it (in a fleet: its own robot's mission
    steps and ``scenario["robot"] = {"index", "count", "start"}``; the network
    description's ``settings`` of the node as ``scenario["node"]``), ``run_dir`` the folder
    its files go into (None: write no files)."""

    role: str = ""
    #: answers reads and takes pin changes, never sends by itself (the world)
    passive: ClassVar[bool] = False
    #: ends its window before each read of the passive participant (``Step.sample_ns``)
    #: and waits for the sample, which comes as ``[READING, frame]`` at that instant
    reads_passive: ClassVar[bool] = False
    #: the scenario tables this type reads (a misspelt table is refused against these)
    scenario_sections: ClassVar[tuple[str, ...]] = ()
    #: keys of the scenario's ``[fleet]`` table this type reads
    fleet_keys: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def outputs_when_lost(cls, t_ns: int) -> list[Envelope]:
        """What this node's wired outputs become at ``t_ns`` when its process dies: the
        hardware's safe state (released H-bridge inputs, say). Default: they hold."""
        return []

    @classmethod
    def check_scenario(cls, scenario: dict[str, Any]) -> None:
        """Refuse a scenario this type cannot run with a ConfigError naming the key, before
        any node is built (cheap checks only; building the node checks the rest)."""

    @classmethod
    def validate_goal(cls, x_m: Any, y_m: Any, theta_rad: Any) -> tuple[float, float, float]:
        """An ``axebot goal`` for this node type, checked where it enters, before anything is
        sent: the goal as floats, or a one-line UserError. Here: three finite numbers; a type
        whose goals travel in a frame narrows this to what the frame carries."""
        for label, unit, value in (("x", "m", x_m), ("y", "m", y_m), ("theta", "rad", theta_rad)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise UserError(f"goal {label}={value!r}: coordinates must be numbers in {unit}")
            if not math.isfinite(value):
                raise UserError(f"goal {label}={value}: coordinates must be finite numbers in {unit}")
        return float(x_m), float(y_m), float(theta_rad)

    @classmethod
    def takes_input(cls) -> bool:
        """Whether outside inputs (``axebot goal``) may be sent to this node type."""
        return cls.external_input is not Participant.external_input

    @cached_property
    def malformed(self) -> MalformedCount:
        """What this node dropped as malformed (grants, envelopes, status queries, frames)."""
        return MalformedCount(self.role)

    @abstractmethod
    def advance(self, t_start_ns: int, t_end_ns: int, inbox: list[Envelope]) -> Step:
        """Run the model over ``[t_start_ns, t_end_ns)``.

        ``inbox`` holds the messages delivered in this window, each at its own
        ``t_ns`` (``t_start_ns <= t_ns < t_end_ns``), in delivery order. Returns
        what the participant sent, each stamped with its virtual send time, and
        where it stopped: a participant ends its window after the instant of its
        first CAN or Ethernet send (a reply could come back before ``t_end_ns``)
        and may end it earlier; messages of the inbox it has not reached yet stay
        its own, to be handled when it gets there. ``Step.lookahead_ns`` is the
        earliest instant it can send again without new input (docs/design.md §3).
        """

    def status(self) -> dict[str, Any]:
        """A JSON-able snapshot for ``axebot status``; called from another thread."""
        return {}

    def external_input(self, t_ns: int, request: dict[str, Any]) -> dict[str, Any]:
        """An input from outside the emulation (a CLI goal), at the instant ``t_ns`` the hub
        admitted it; the node's ``advance`` calls it for each INPUT envelope and sends the
        answer back as a REPLY. Override it to take inputs."""
        raise ValueError(f"{self.role} takes no external input")

    def answer_input(self, env: Envelope) -> Envelope:
        """The REPLY to an INPUT envelope: ``external_input``'s answer with ``ok`` and the
        instant it took effect, or ``ok: false`` and why (whatever a client sends gets one)."""
        request_id, request = env.payload
        try:
            answer = {"ok": True, "t_virtual_ns": env.t_ns, **self.external_input(env.t_ns, request)}
        except (ValueError, TypeError, AttributeError) as err:
            answer = {"ok": False, "error": str(err)}
        return Envelope(env.t_ns, REPLY, [request_id, answer])

    def close(self) -> None:  # noqa: B027 - an optional hook: most participants write no files
        """Flush and close the files the participant writes into the run directory."""


def run_file(run_dir: str | Path, name: str) -> Path:
    path = Path(run_dir) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


FLUSH_EVERY_NS = 100_000_000


class RecordFile:
    """A run file that survives a ``kill -9`` of its process: records go to the disk
    whole, at the latest 100 ms of virtual time after they were written. The buffer is
    far larger than 100 ms of records, so only ``written`` ever flushes it, always at a
    record boundary."""

    BUFFER_BYTES = 1 << 20

    def __init__(self, path: Path, mode: str = "w") -> None:
        text = "b" not in mode
        self.file = open(path, mode, buffering=self.BUFFER_BYTES, **({"newline": ""} if text else {}))
        self._flush_at_ns = FLUSH_EVERY_NS

    def written(self, t_ns: int) -> None:
        """Whole records up to virtual ``t_ns`` are in the buffer: on disk if it is time."""
        if t_ns >= self._flush_at_ns:
            self.file.flush()
            self._flush_at_ns = (t_ns // FLUSH_EVERY_NS + 1) * FLUSH_EVERY_NS

    def close(self) -> None:
        self.file.close()
