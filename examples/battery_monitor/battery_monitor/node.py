"""The battery-monitor board: every 100 ms its firmware samples the pack voltage with the
ADC, integrates the charge drawn, and reports on CAN (BatteryStatus, battery.dbc); once
the voltage falls below the alarm threshold it also sends BatteryAlarm.

The pack is a model of its own (the board measures its own battery, not the plant's):
a 3-cell Li-ion pack, open-circuit voltage linear in the state of charge between the
scenario's ``empty_v`` and ``full_v``, minus the drawn current times the internal
resistance. Its settings are the scenario's ``[battery]`` table.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from network.scenario import check_keys, require_number, section
from nodes.board import KernelBoard
from nodes.rtos import compute

SETTINGS = {"capacity_ah": 2.2, "full_v": 12.6, "empty_v": 9.0, "resistance_ohm": 0.05,
            "current_a": 1.5, "start_charge": 1.0, "alarm_v": 10.5, "adc_bits": 12, "adc_full_scale_v": 16.0}


class BatteryMonitor(KernelBoard):
    """Node type ``battery-monitor``."""

    dbc = "battery.dbc"
    scenario_sections = ("battery",)
    kernel_settings = {"tick_hz": 1000}

    def firmware(self, scenario: dict[str, Any]) -> None:
        table = section(scenario, "battery")
        check_keys(table, tuple(SETTINGS), "battery")
        self.cfg = {k: float(require_number(table.get(k, v), f"battery.{k}", minimum=0)) for k, v in SETTINGS.items()}
        self.charge = self.cfg["start_charge"]
        self.voltage_v = self._pack_voltage()
        self.frames_sent = 0
        self.alarmed = False
        self.periodic_task("monitor", priority=2, period_ms=100, job=self.monitor)

    def monitor(self):
        """One job: the ADC conversion, the charge update, the report."""
        yield compute(40_000)                   # 40 µs: conversion, filter, frame
        self.charge = max(0.0, self.charge - self.cfg["current_a"] * 0.1 / 3600 / self.cfg["capacity_ah"])
        self.voltage_v = self._adc(self._pack_voltage())
        low = self.voltage_v < self.cfg["alarm_v"]
        self.send_signals("BatteryStatus", {"voltage": self.voltage_v, "current": self.cfg["current_a"],
                                            "charge": round(self.charge * 200) / 2, "alarm": int(low)})
        self.frames_sent += 1
        if low and not self.alarmed:
            self.alarmed = True
            self.send_signals("BatteryAlarm", {"voltage": self.voltage_v})
            self.frames_sent += 1

    def _pack_voltage(self) -> float:
        c = self.cfg
        return c["empty_v"] + (c["full_v"] - c["empty_v"]) * self.charge - c["current_a"] * c["resistance_ohm"]

    def _adc(self, volts: float) -> float:
        """What the ADC reads: quantised to its bits over its full scale, in millivolt steps."""
        steps = (1 << int(self.cfg["adc_bits"])) - 1
        code = min(steps, max(0, round(volts / self.cfg["adc_full_scale_v"] * steps)))
        return round(code * self.cfg["adc_full_scale_v"] / steps, 3)

    def report(self) -> dict[str, Any]:
        return {"voltage_v": self.voltage_v, "charge_pct": round(self.charge * 100, 2), "alarm": self.alarmed,
                "frames_sent": self.frames_sent,
                "summary": f"battery {self.voltage_v:.3f} V, {self.charge * 100:.1f} % charge, "
                           f"{self.frames_sent} frames sent{', LOW VOLTAGE' if self.alarmed else ''}"}


NETWORK = Path(__file__).with_name("network.toml")
