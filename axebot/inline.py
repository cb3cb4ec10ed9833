"""One process, no Zenoh: the same hub logic and participants, for batch runs and tests.

``InlineRun(scenario, run_dir, duration_s).run()`` writes the same files as ``axebot
up`` would (telemetry, ground truth, CAN log, traces) and, for the same scenario and
seed, the same bytes.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any, Callable

from axebot import networks
from network import fleet
from network.conductor import run_settings
from network.errors import ConfigError
from network.host import InlineTransport
from network.hub_core import HubCore
from network.media import Media
from network.rounding import rounded
from network.scenario import check_keys, section
from network.topology import Topology, build_all, check_types
from network import run_files

GENERIC_SECTIONS = ("name", "description", "run", "mission", "report", "replay_of", "fleet", "network")


def check_scenario(scenario: dict[str, Any], topology: Topology | None = None) -> None:
    """Build every model once, so a bad scenario is refused before any process starts."""
    topology = topology or networks.of_scenario(scenario)
    if "task" in scenario and "kernel" in scenario:
        raise ConfigError(f"{scenario.get('name')}: a task set for the kernel alone; run it with "
                          "'axebot schedule FILE', not 'axebot up'")
    check_types(topology)
    check_keys(scenario, (*GENERIC_SECTIONS, *topology.scenario_sections()), "scenario")
    check_keys(section(scenario, "report"), ("transient_s",), "report")
    fleet.check(scenario, topology.fleet_keys())
    with tempfile.TemporaryDirectory() as tmp:
        Media(topology, scenario, run_settings(scenario)["seed"])
        for participant in build_all(topology, scenario, Path(tmp)):
            participant.close()


class InlineRun:
    """The whole network in this process: the same conductor, media and participants
    as ``axebot up``, no Zenoh and no other process, and the same files.

    ``speed`` paces it like a distributed run (None: as fast as possible); ``warn`` hears,
    once, if a paced run cannot keep up with the wall clock.
    ``participants`` maps each role to its model, to look at firmware or plant state.
    """

    def __init__(self, scenario: dict[str, Any], run_dir: Path, duration_s: float | None,
                 speed: float | None = None, warn: Callable[[str], None] | None = None,
                 topology: Topology | None = None) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / run_files.SCENARIO).write_text(json.dumps(scenario, indent=2, sort_keys=True) + "\n")
        self.topology = topology or networks.of_scenario(scenario)
        self.topology.write(run_dir)
        # no outside input reaches an inline run but what its caller logs: an empty log
        # says so to a replay and to a reader looking for one (the Python API writes its own)
        (run_dir / run_files.INPUTS).touch()
        self.run_dir = run_dir
        built = build_all(self.topology, scenario, run_dir)
        self.participants = {p.role: p for p in built}
        self.transport = InlineTransport(built)
        end_ns = None if duration_s is None else int(round(duration_s * 1e9))
        self.core = HubCore(self.topology, scenario, run_dir, self.transport, end_ns, speed, warn)
        self.media, self.conductor = self.core.media, self.core.conductor

    def run(self, should_stop: Callable[[], bool] = lambda: False, recording: bool = True) -> dict[str, Any]:
        """Run to the end (or until ``should_stop()``), close every file, write
        ``hub_stats.json`` as the hub would and ``run.mcap`` (``recording=False``: the caller
        writes it, as ``axebot up`` does beside the summary), and return those statistics."""
        try:
            reason = self.conductor.run(should_stop)
        finally:
            self.close()
        stats = self.write_stats(reason)
        if recording:
            from axebot.mcap_record import write_mcap
            write_mcap(self.run_dir)
        return stats

    def write_stats(self, reason: str) -> dict[str, Any]:
        c = self.conductor
        stats = rounded({"t_virtual_s": c.t_ns / 1e9, "ended_by": reason, "mode": "inline",
                         "real_time_factor": round(c.pacer.real_time_factor(c.t_ns), 3),
                         **c.stats(), **self.media.stats()})
        (self.run_dir / run_files.HUB_STATS).write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")
        return stats

    def close(self) -> None:
        self.transport.close()
        self.core.close()
