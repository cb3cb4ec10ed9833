"""Task introspection calls: uxTaskGetStackHighWaterMark (tasks.c).

``TaskInfoCalls`` is mixed into ``Kernel``. The stack model is the one of
docs/rtos.md "Stack": a compute declares how deep it goes
(``compute(ns, stack_bytes=N)``), a switched-out task holds one context frame
(64 B), and the configured size is ``create_task(..., stack_bytes=...)``.
uxTaskGetStackHighWaterMark (FreeRTOS-Kernel tasks.c at 4269c69,
prvTaskCheckFreeStackSpace) counts the never-written words at the end of the
stack: here the configured size minus the deepest use so far, in StackType_t
words (4 bytes on the Cortex-M3), and 0 once the stack has overflowed (every
word was written).
"""

from __future__ import annotations

from typing import Any

from .objects import Task

STACK_WORD_BYTES = 4   # StackType_t on the Cortex-M3 port (portSTACK_TYPE uint32_t)


class StackHighWaterMark:
    __slots__ = ("task_name",)

    def __init__(self, task_name: str | None) -> None:
        self.task_name = task_name


def stack_high_water_mark(task_name: str | None = None) -> StackHighWaterMark:
    """uxTaskGetStackHighWaterMark(xTask): the least free stack so far, in words
    (None: the calling task)."""
    return StackHighWaterMark(task_name)


class TaskInfoCalls:
    """Task-level introspection calls (mixed into Kernel)."""

    def _task_info_calls(self) -> dict[type, Any]:
        return {StackHighWaterMark: self._t_stack_high_water_mark}

    def _t_stack_high_water_mark(self, task: Task, call: StackHighWaterMark) -> int:
        target = task if call.task_name is None else self.task(call.task_name)
        return max(0, target.stack_high_water_bytes) // STACK_WORD_BYTES
