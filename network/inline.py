"""One process, no Zenoh: the same hub logic and participants, for batch runs and tests.

``run_inline(scenario, run_dir, duration_s)`` writes the same files as ``axebot
up`` would (telemetry, ground truth, CAN log, PSoC trace) and, for the same
scenario and seed, the same bytes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from network.can.recorder import BusRecorder
from network.conductor import Conductor, ConductorConfig, Pacer, run_settings
from network.host import InlineTransport
from network.media import Media
from network.errors import ConfigError
from network.scenario import check_keys, section
from nodes.mbed.gateway import MbedGateway
from nodes.netpc.agent import NetpcAgent
from nodes.psoc.node import PsocNode
from plant.participant import PlantNode


def build_participants(scenario: dict[str, Any], run_dir: Path | None) -> list:
    return [PlantNode(scenario, run_dir), PsocNode(scenario, run_dir),
            MbedGateway(scenario, run_dir), NetpcAgent(scenario, run_dir)]


SCENARIO_SECTIONS = ("name", "description", "run", "can", "ethernet", "mbed", "psoc", "plant", "mission", "report",
                     "replay_of")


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


def run_inline(scenario: dict[str, Any], run_dir: Path, duration_s: float) -> dict[str, Any]:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "scenario.json").write_text(json.dumps(scenario, indent=2, sort_keys=True) + "\n")
    settings = run_settings(scenario)
    recorder = BusRecorder(run_dir / "can.log")
    media = Media(scenario, settings["seed"], on_can_frame=lambda msg, sender: recorder.record(msg))
    transport = InlineTransport(build_participants(scenario, run_dir))
    conductor = Conductor(transport, media, ConductorConfig(settings["quantum_ns"], int(round(duration_s * 1e9))),
                          Pacer(None))
    try:
        conductor.run()
    finally:
        transport.close()
        recorder.close()
    return media.stats()
