"""One process, no Zenoh: the same hub logic and participants, for batch runs and tests.

``InlineRun(scenario, run_dir, duration_s).run()`` writes the same files as ``axebot
up`` would (telemetry, ground truth, CAN log, PSoC trace) and, for the same
scenario and seed, the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

from network.can.recorder import BusRecorder
from network.conductor import Conductor, ConductorConfig, Pacer, run_settings
from network.host import InlineTransport
from network.media import Media
from network.errors import ConfigError
from network.rounding import rounded
from network.scenario import check_keys, section
from nodes.mbed.gateway import MbedGateway
from nodes.netpc.agent import NetpcAgent
from nodes.psoc.node import PsocNode
from plant.participant import PlantNode


def build_participants(scenario: dict[str, Any], run_dir: Path | None) -> list:
    return [PlantNode(scenario, run_dir), PsocNode(scenario, run_dir),
            MbedGateway(scenario, run_dir), NetpcAgent(scenario, run_dir)]


SCENARIO_SECTIONS = ("name", "description", "run", "can", "ethernet", "mbed", "psoc", "plant", "mission", "report",
                     "replay_of", "fleet")


def check_scenario(scenario: dict[str, Any]) -> None:
    """Build every model once, so a bad scenario is refused before any process starts."""
    import tempfile
    if "task" in scenario and "kernel" in scenario:
        raise ConfigError(f"{scenario.get('name')}: a task set for the kernel alone; run it with "
                          "'axebot schedule FILE', not 'axebot up'")
    check_keys(scenario, SCENARIO_SECTIONS, "scenario")
    check_keys(section(scenario, "report"), ("transient_s",), "report")
    with tempfile.TemporaryDirectory() as tmp:
        Media(scenario, run_settings(scenario)["seed"])
        for participant in build_participants(scenario, Path(tmp)):
            participant.close()


class InlineRun:
    """The whole network in this process: the same conductor, media and participants
    as ``axebot up``, no Zenoh and no other process, and the same files.

    ``speed`` paces it like a distributed run (None: as fast as possible); ``warn`` hears,
    once, if a paced run cannot keep up with the wall clock.
    ``participants`` maps each role to its model, to look at firmware or plant state.
    """

    def __init__(self, scenario: dict[str, Any], run_dir: Path, duration_s: float | None,
                 speed: float | None = None, warn: Callable[[str], None] | None = None) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "scenario.json").write_text(json.dumps(scenario, indent=2, sort_keys=True) + "\n")
        self.run_dir = run_dir
        settings = run_settings(scenario)
        self.recorder = BusRecorder(run_dir / "can.log", epoch_s=settings["epoch_s"])
        self.media = Media(scenario, settings["seed"], on_can_frame=lambda msg, sender: self.recorder.record(msg))
        built = build_participants(scenario, run_dir)
        self.participants = {p.role: p for p in built}
        self.transport = InlineTransport(built)
        end_ns = None if duration_s is None else int(round(duration_s * 1e9))
        self.conductor = Conductor(self.transport, self.media, ConductorConfig(end_ns), Pacer(speed, warn))

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> dict[str, Any]:
        """Run to the end (or until ``should_stop()``), close every file, write
        ``hub_stats.json`` as the hub would and ``run.mcap``, and return those statistics."""
        try:
            reason = self.conductor.run(should_stop)
        finally:
            self.close()
        stats = self.write_stats(reason)
        from axebot.mcap_record import write_mcap
        write_mcap(self.run_dir)
        return stats

    def write_stats(self, reason: str) -> dict[str, Any]:
        c = self.conductor
        stats = rounded({"t_virtual_s": c.t_ns / 1e9, "ended_by": reason, "mode": "inline",
                         "real_time_factor": round(c.pacer.real_time_factor(c.t_ns), 3),
                         **c.stats(), **self.media.stats()})
        (self.run_dir / "hub_stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")
        return stats

    def close(self) -> None:
        self.transport.close()
        self.recorder.close()
