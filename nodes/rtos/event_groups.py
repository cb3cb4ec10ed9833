"""Event groups: event_groups.c.

``EventGroupCalls`` is mixed into ``Kernel``. The rules, from FreeRTOS-Kernel
event_groups.c (and tasks.c) at 4269c69:

- waiters are kept in block order, not by priority
  (vTaskPlaceOnUnorderedEventList, tasks.c line 5404: listINSERT_END);
- xEventGroupWaitBits (line 312): if the condition holds now (any of the bits,
  or all with ``wait_for_all``) it returns the bits at once and clears the
  waited bits with ``clear_on_exit``; with no timeout it returns the bits
  (the caller sees the condition unmet); else it blocks. A task unblocked by a
  set gets the group's bits *as they were when the set matched it*, before
  any clear-on-exit (the event list item value, line 626): there is no
  re-check. A task whose timeout ends the wait gets the bits at that moment
  and, if the condition happens to hold then, clears them (line 423-440);
- xEventGroupSetBits (line 547), with the scheduler suspended: OR the bits in,
  walk every waiter in order and unblock each whose condition holds
  (vTaskRemoveFromUnorderedEventList: straight to its ready list, a yield
  pending if it outranks the caller), then clear the union of the waited bits
  of the unblocked clear-on-exit waiters; xTaskResumeAll yields if pending.
  It returns the bits after that clear;
- xEventGroupClearBits (line 472) returns the bits before the clear;
- xEventGroupSetBitsFromISR (line 826) does not touch the group: it sends
  vEventGroupSetBitsCallback to the timer service task
  (xTimerPendFunctionCallFromISR), which sets the bits in task context later;
  it returns pdPASS if the message was queued. So it needs the timer service
  (``k.timer_service()`` or any software timer).

Trace: ``eg_set`` (name: the group, arg: the bits after the set), ``eg_clear``
(arg: the bits after), ``eg_wait`` (name: the group, arg: the waiting task)
when a task blocks, ``eg_wake`` (arg: the task) when a set unblocks it,
``eg_timeout`` (arg: the task) when its timeout ends the wait.
"""

from __future__ import annotations

from typing import Any, Generator

from .objects import STOP, EventList, KernelError, Task
from .syscalls import PORT_MAX_DELAY, SendFromIsr, _ticks


class UnorderedEventList(EventList):
    """An event list in block order (listINSERT_END), for event-group waiters."""

    __slots__ = ()

    def insert(self, task: Task) -> None:
        task.event_priority = task.priority
        self.tasks.append(task)


class EventGroup:
    """EventGroup_t: ``bits`` (uxEventBits, 24 usable bits) and the waiters."""

    __slots__ = ("name", "bits", "waiters", "waits", "unblocked", "kernel")

    def __init__(self, name: str, kernel: Any) -> None:
        self.name = name
        self.bits = 0
        self.waiters = UnorderedEventList()
        self.waits: dict[Task, tuple[int, bool, bool]] = {}   # task -> (bits, clear, all)
        self.unblocked: dict[Task, int] = {}                   # task -> bits when set woke it
        self.kernel = kernel

    def __repr__(self) -> str:
        return f"<EventGroup {self.name} bits={self.bits:#x}>"


EVENT_BITS_MASK = 0x00FF_FFFF   # configUSE_16_BIT_TICKS = 0: the top byte is control bits


class WaitBits:
    __slots__ = ("group", "bits", "clear_on_exit", "wait_for_all", "timeout")

    def __init__(self, group: EventGroup, bits: int, clear_on_exit: bool, wait_for_all: bool,
                 timeout: int) -> None:
        self.group = group
        self.bits = bits
        self.clear_on_exit = clear_on_exit
        self.wait_for_all = wait_for_all
        self.timeout = timeout


class SetBits:
    __slots__ = ("group", "bits")

    def __init__(self, group: EventGroup, bits: int) -> None:
        self.group = group
        self.bits = bits


class ClearBits:
    __slots__ = ("group", "bits")

    def __init__(self, group: EventGroup, bits: int) -> None:
        self.group = group
        self.bits = bits


def _bits(value: Any, what: str) -> int:
    if type(value) is not int or not 0 < value <= EVENT_BITS_MASK:
        raise ValueError(f"{what}={value!r}: event bits are an int in 1..0x{EVENT_BITS_MASK:X} "
                         "(the top byte of EventBits_t is the kernel's)")
    return value


def wait_bits(group: EventGroup, bits: int, clear_on_exit: bool = True, wait_for_all: bool = False,
              timeout_ticks: int = PORT_MAX_DELAY) -> WaitBits:
    """xEventGroupWaitBits: the group's bits when the wait ended (test them: on a
    timeout the condition is unmet)."""
    return WaitBits(group, _bits(bits, "wait_bits bits"), bool(clear_on_exit), bool(wait_for_all),
                    _ticks(timeout_ticks, "wait_bits timeout_ticks"))


def set_bits(group: EventGroup, bits: int) -> SetBits:
    """xEventGroupSetBits: the bits after waiters' clear-on-exit."""
    return SetBits(group, _bits(bits, "set_bits bits"))


def clear_bits(group: EventGroup, bits: int) -> ClearBits:
    """xEventGroupClearBits: the bits before the clear."""
    return ClearBits(group, _bits(bits, "clear_bits bits"))


def set_bits_from_isr(group: EventGroup, bits: int, yield_from_isr: bool = True) -> SendFromIsr:
    """xEventGroupSetBitsFromISR (+ portYIELD_FROM_ISR): the set is done later by
    the timer service task. True if the message was queued."""
    service = group.kernel._timer_service
    if service is None:
        raise KernelError(f"event group {group.name!r}: set_bits_from_isr needs the timer service task "
                          "(xTimerPendFunctionCallFromISR): call k.timer_service() or create a timer "
                          "before the scheduler starts")
    message = group.kernel.pend_function_call(_set_in_daemon, group, _bits(bits, "set_bits_from_isr bits"))
    return SendFromIsr(service.queue, message, bool(yield_from_isr))


def _set_in_daemon(group: EventGroup, bits: int) -> Generator:
    """vEventGroupSetBitsCallback, run by the timer service task."""
    yield SetBits(group, bits)


def _condition(current: int, bits: int, wait_for_all: bool) -> bool:
    """prvTestWaitCondition."""
    return (current & bits) == bits if wait_for_all else bool(current & bits)


class EventGroupCalls:
    """xEventGroupCreate and the task-level event-group calls (mixed into Kernel)."""

    def _event_group_calls(self) -> dict[type, Any]:
        return {WaitBits: self._t_wait_bits, SetBits: self._t_set_bits, ClearBits: self._t_clear_bits}

    def create_event_group(self, name: str) -> EventGroup:
        """xEventGroupCreate: all bits clear."""
        group = EventGroup(self._new_name(name, "event group"), self)
        self._objects[name] = group
        return group

    def _t_wait_bits(self, task: Task, call: WaitBits) -> Any:
        group = call.group
        current = group.bits
        if _condition(current, call.bits, call.wait_for_all):
            if call.clear_on_exit:
                self._eg_change(group, group.bits & ~call.bits, "eg_clear")
            return current
        if call.timeout == 0:
            return current
        group.waits[task] = (call.bits, call.clear_on_exit, call.wait_for_all)
        self._emit("eg_wait", group.name, task.name)
        self._block(task, group.waiters, self._deadline(call.timeout))
        task.retry = (self._eg_wait_end, (group,))
        return STOP

    def _eg_wait_end(self, task: Task, group: EventGroup) -> int:
        """After the block: the bits a set handed over, or the timeout's re-test."""
        bits, clear_on_exit, wait_for_all = group.waits.pop(task)
        if task in group.unblocked:
            return group.unblocked.pop(task)
        self._emit("eg_timeout", group.name, task.name)
        current = group.bits
        if _condition(current, bits, wait_for_all) and clear_on_exit:
            self._eg_change(group, current & ~bits, "eg_clear")
        return current

    def _t_set_bits(self, task: Task, call: SetBits) -> int:
        group = call.group
        self._eg_change(group, group.bits | call.bits, "eg_set")
        to_clear = 0
        higher = False
        for waiter in list(group.waiters.tasks):
            bits, clear_on_exit, wait_for_all = group.waits[waiter]
            if not _condition(group.bits, bits, wait_for_all):
                continue
            if clear_on_exit:
                to_clear |= bits
            group.waiters.remove(waiter)
            waiter.wait_list = None
            waiter.delay_seq = None            # its delayed-list entry goes stale
            group.unblocked[waiter] = group.bits
            self._emit("eg_wake", group.name, waiter.name)
            self._make_ready(waiter)
            higher = higher or waiter.priority > self.current.priority
        if to_clear:
            self._eg_change(group, group.bits & ~to_clear, "eg_clear")
        if higher:
            self._pendsv = True                # xTaskResumeAll: xYieldPending -> yield
        return group.bits

    def _t_clear_bits(self, task: Task, call: ClearBits) -> int:
        group = call.group
        before = group.bits
        self._eg_change(group, before & ~call.bits, "eg_clear")
        return before

    def _eg_change(self, group: EventGroup, bits: int, kind: str) -> None:
        group.bits = bits
        self._emit(kind, group.name, bits)

