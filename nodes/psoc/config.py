"""The PSoC firmware's build-time constants, read from the scenario's [psoc] tables.

What a PSoC Creator project would fix in its headers (task table, gains,
periods, geometry the firmware assumes, peripheral widths) is data here; a
misspelt key is refused with the known keys beside it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from network.errors import ConfigError
from network.scenario import check_keys, require_number, section
from nodes.rtos import KernelConfig

PSOC_TABLES = ("kernel", "control", "tasks", "isr", "peripherals")
KERNEL_KEYS = tuple(KernelConfig.__dataclass_fields__)
CONTROL_KEYS = ("t_c_ms", "t_m_ms", "kp", "ki", "wheel_kp", "wheel_ki", "wheel_limit_radps",
                "wheel_radius_m", "wheel_base_m", "encoder_counts_per_rev", "battery_v")
TASK_KEYS = ("priority", "stack_bytes", "cost_us")
ISR_KEYS = ("nvic_priority", "cost_us")
PERIPHERAL_KEYS = ("quaddec_bits", "can_rx_fifo", "pwm_period_counts")
FIRMWARE_TASKS = ("kinematic", "motor")


@dataclass(frozen=True)
class TaskSpec:
    name: str
    priority: int
    stack_bytes: int
    cost_ns: int


@dataclass(frozen=True)
class PsocConfig:
    kernel: KernelConfig
    t_c_ns: int
    t_m_ns: int
    kp: tuple[float, float, float]
    ki: tuple[float, float, float]
    wheel_kp: float
    wheel_ki: float
    wheel_limit_radps: float
    wheel_radius_m: float
    wheel_base_m: float
    encoder_counts_per_rev: int
    battery_v: float
    tasks: dict[str, TaskSpec]
    isr_nvic_priority: int
    isr_cost_ns: int
    quaddec_bits: int
    can_rx_fifo: int
    pwm_period_counts: int

    @property
    def tick_period_ns(self) -> int:
        return self.kernel.tick_period_ns


def _ns(us: float) -> int:
    return int(round(us * 1000))


def _vec3(value: Any, where: str) -> tuple[float, float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value] * 3
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{where}: expected a number or [x, y, theta] (the diagonal of the gain matrix)")
    return tuple(float(require_number(v, where, minimum=0)) for v in value)


def load_psoc_config(scenario: dict[str, Any]) -> PsocConfig:
    psoc = section(scenario, "psoc")
    check_keys(psoc, PSOC_TABLES, "psoc")
    kernel_table = psoc.get("kernel", {})
    check_keys(kernel_table, KERNEL_KEYS, "psoc.kernel")
    kernel = KernelConfig(**kernel_table)
    c = psoc.get("control", {})
    check_keys(c, CONTROL_KEYS, "psoc.control")

    def num(key: str, default: float, **kw: Any) -> float:
        return require_number(c.get(key, default), f"psoc.control.{key}", **kw)

    tasks_table = psoc.get("tasks", {})
    check_keys(tasks_table, FIRMWARE_TASKS, "psoc.tasks")
    tasks = {}
    for name in FIRMWARE_TASKS:
        t = tasks_table.get(name)
        if t is None:
            raise ConfigError(f"psoc.tasks.{name}: missing (every task of the firmware needs a row)")
        check_keys(t, TASK_KEYS, f"psoc.tasks.{name}")
        tasks[name] = TaskSpec(
            name,
            int(require_number(t.get("priority"), f"psoc.tasks.{name}.priority", minimum=1,
                               maximum=kernel.max_priorities - 1, integer=True)),
            int(require_number(t.get("stack_bytes", 512), f"psoc.tasks.{name}.stack_bytes", minimum=128,
                               integer=True)),
            _ns(require_number(t.get("cost_us", 0), f"psoc.tasks.{name}.cost_us", minimum=0)))
    isr = psoc.get("isr", {})
    check_keys(isr, ISR_KEYS, "psoc.isr")
    per = psoc.get("peripherals", {})
    check_keys(per, PERIPHERAL_KEYS, "psoc.peripherals")
    t_c_ns = _ns(num("t_c_ms", 50, minimum=1) * 1000)
    t_m_ns = _ns(num("t_m_ms", 10, minimum=1) * 1000)
    if t_m_ns > t_c_ns:
        raise ConfigError(f"psoc.control: T_M = {t_m_ns / 1e6:g} ms must not exceed T_C = {t_c_ns / 1e6:g} ms (§5)")
    return PsocConfig(
        kernel=kernel, t_c_ns=t_c_ns, t_m_ns=t_m_ns,
        kp=_vec3(c.get("kp", 3.0), "psoc.control.kp"), ki=_vec3(c.get("ki", 0.002), "psoc.control.ki"),
        wheel_kp=float(num("wheel_kp", 0.239, minimum=0)), wheel_ki=float(num("wheel_ki", 0.051, minimum=0)),
        wheel_limit_radps=float(num("wheel_limit_radps", 45.0, minimum=0.1)),
        wheel_radius_m=float(num("wheel_radius_m", 0.025, minimum=0.001)),
        wheel_base_m=float(num("wheel_base_m", 0.080, minimum=0.001)),
        encoder_counts_per_rev=int(num("encoder_counts_per_rev", 1216, minimum=1, integer=True)),
        battery_v=float(num("battery_v", 7.2, minimum=0.1)),
        tasks=tasks,
        isr_nvic_priority=int(require_number(isr.get("nvic_priority", 5), "psoc.isr.nvic_priority",
                                             minimum=0, maximum=7, integer=True)),
        isr_cost_ns=_ns(require_number(isr.get("cost_us", 0), "psoc.isr.cost_us", minimum=0)),
        quaddec_bits=int(require_number(per.get("quaddec_bits", 16), "psoc.peripherals.quaddec_bits",
                                        integer=True)),
        can_rx_fifo=int(require_number(per.get("can_rx_fifo", 16), "psoc.peripherals.can_rx_fifo",
                                       minimum=1, integer=True)),
        pwm_period_counts=int(require_number(per.get("pwm_period_counts", 1000),
                                             "psoc.peripherals.pwm_period_counts", minimum=1, integer=True)),
    )
