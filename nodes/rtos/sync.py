"""Semaphores, queues, mutexes and task notifications: the queue.c half of the kernel.

``SyncCalls`` is mixed into ``Kernel`` (kernel.py, the tasks.c half: CPU,
scheduler, lists, delays). The handlers here run a task's or an ISR's kernel
call and return the C function's result to the body, or ``STOP`` when the task
blocks. A blocking call stores itself in ``task.retry``: when the task runs
again it re-runs the same loop body, as the ``for(;;)`` loops of
xQueueSemaphoreTake / xQueueReceive / xQueueGenericSend re-check the object
(there is no direct hand-off to a woken task).

Trace records: sem_give / sem_give_failed / sem_take / sem_timeout (queues use
the same kinds), mutex_lock / mutex_unlock, priority; release / release_lost
for the tasks released by the object.
"""

from __future__ import annotations

from typing import Any

from .objects import READY, STOP, IsrRun, KernelError, Mutex, Queue, Semaphore, Task
from .syscalls import (
    Give, GiveFromIsr, NotifyGive, NotifyGiveFromIsr, NotifyTake, Receive, Send, SendFromIsr, Take,
)


class SyncCalls:
    """Kernel calls on semaphores, queues and mutexes (mixed into Kernel)."""

    # -------------------------------------------------------- semaphores

    def _t_take(self, task: Task, call: Take) -> Any:
        """xSemaphoreTake from a task (a mutex goes to _mutex_take)."""
        obj = call.obj
        deadline = self._deadline(call.timeout)
        if isinstance(obj, Mutex):
            return self._mutex_take(task, obj, deadline, False)
        if not isinstance(obj, Semaphore):
            raise KernelError(f"task {task.name!r}: take({obj!r}) needs a semaphore or mutex")
        if task.release is obj:
            self._close_job(task)
        return self._sem_take(task, obj, deadline)

    def _sem_take(self, task: Task, sem: Semaphore, deadline: int | None) -> Any:
        """xQueueSemaphoreTake's loop body."""
        if sem.count:
            sem.count -= 1
            self._emit("sem_take", sem.name, task.name)
            if task.release is sem:
                task.in_job = True
            return True
        if deadline is not None and deadline <= self.tick_count:
            self._emit("sem_timeout", sem.name, task.name)
            return False
        self._block(task, sem.rx_waiters, deadline)
        task.retry = (self._sem_take, (sem, deadline))
        return STOP

    def _t_give(self, task: Task, call: Give) -> bool:
        """xSemaphoreGive from a task (a mutex goes to _mutex_give)."""
        obj = call.obj
        if isinstance(obj, Mutex):
            return self._mutex_give(task, obj)
        if not isinstance(obj, Semaphore):
            raise KernelError(f"task {task.name!r}: give({obj!r}) needs a semaphore or mutex")
        woken = self._sem_give(obj, task.name)
        if woken:
            self._pendsv = True          # queueYIELD_IF_USING_PREEMPTION
        return woken is not None

    def _sem_give(self, sem: Semaphore, giver: str) -> bool | None:
        """xQueueGenericSend(FromISR) on a semaphore; returns None if the give
        failed, else whether a higher-priority task was woken.

        A give to a full semaphore fails (errQUEUE_FULL): for a release
        semaphore that release is lost (Book §7.4.4).
        """
        if sem.count >= sem.max_count:
            self._give_failed(sem, giver)
            return None
        sem.count += 1
        self._emit("sem_give", sem.name, giver)
        for task in sem.release_tasks:
            self._release(task)
        if sem.rx_waiters:
            return self._unblock_from_event(sem.rx_waiters)
        return False

    def _give_failed(self, obj: Semaphore | Queue, giver: str) -> None:
        self._emit("sem_give_failed", obj.name, giver)
        for task in obj.release_tasks:
            self._emit("release_lost", task.name)

    # ------------------------------------------------------------ queues

    def _t_send(self, task: Task, call: Send) -> Any:
        """xQueueSendToBack from a task."""
        q = call.obj
        if not isinstance(q, Queue):
            raise KernelError(f"task {task.name!r}: send({q!r}) needs a queue")
        return self._queue_send(task, q, call.item, self._deadline(call.timeout))

    def _queue_send(self, task: Task, q: Queue, item: Any, deadline: int | None) -> Any:
        """xQueueGenericSend's loop body (queueSEND_TO_BACK)."""
        if len(q.items) < q.length:
            if self._queue_put(q, item, task.name):
                self._pendsv = True
            return True
        if deadline is not None and deadline <= self.tick_count:
            self._give_failed(q, task.name)
            return False
        self._block(task, q.tx_waiters, deadline)
        task.retry = (self._queue_send, (q, item, deadline))
        return STOP

    def _queue_put(self, q: Queue, item: Any, giver: str) -> bool:
        q.items.append(item)
        self._emit("sem_give", q.name, giver)
        for task in q.release_tasks:
            self._release(task)
        if q.rx_waiters:
            return self._unblock_from_event(q.rx_waiters)
        return False

    def _t_receive(self, task: Task, call: Receive) -> Any:
        """xQueueReceive from a task."""
        q = call.obj
        if not isinstance(q, Queue):
            raise KernelError(f"task {task.name!r}: receive({q!r}) needs a queue")
        if task.release is q:
            self._close_job(task)
        return self._queue_receive(task, q, self._deadline(call.timeout))

    def _queue_receive(self, task: Task, q: Queue, deadline: int | None) -> Any:
        """xQueueReceive's loop body."""
        if q.items:
            item = q.items.popleft()
            self._emit("sem_take", q.name, task.name)
            if task.release is q:
                task.in_job = True
            if q.tx_waiters and self._unblock_from_event(q.tx_waiters):
                self._pendsv = True
            return item
        if deadline is not None and deadline <= self.tick_count:
            self._emit("sem_timeout", q.name, task.name)
            return None
        self._block(task, q.rx_waiters, deadline)
        task.retry = (self._queue_receive, (q, deadline))
        return STOP

    # ----------------------------------------------------------- mutexes

    def _mutex_take(self, task: Task, m: Mutex, deadline: int | None, inherited: bool) -> Any:
        """xQueueSemaphoreTake on a mutex: xTaskPriorityInherit when it blocks."""
        holder = m.holder
        if holder is None:
            m.holder = task
            task.mutexes_held += 1
            self._emit("mutex_lock", m.name, task.name)
            return True
        if holder is task:
            raise KernelError(f"task {task.name!r} locks mutex {m.name!r} it already holds "
                              "(a plain mutex is not recursive: this deadlocks in FreeRTOS)")
        if deadline is not None and deadline <= self.tick_count:
            self._emit("sem_timeout", m.name, task.name)
            if inherited:
                self._disinherit_after_timeout(m)
            return False
        if holder.priority < task.priority:
            self._set_priority(holder, task.priority)
        # xInheritanceOccurred: the holder runs above its base priority because of us.
        inherited = inherited or holder.base_priority < task.priority
        self._block(task, m.waiters, deadline)
        task.retry = (self._mutex_take, (m, deadline, inherited))
        return STOP

    def _mutex_give(self, task: Task, m: Mutex) -> bool:
        """xSemaphoreGive on a mutex: xTaskPriorityDisinherit, then wake a waiter.

        The yield follows xQueueGenericSend (queue.c at FreeRTOS-Kernel 4269c69,
        lines 1043-1068): prvCopyDataToQueue disinherits first (line 2413,
        xTaskPriorityDisinherit in tasks.c lines 6799-6880, which returns pdTRUE
        whenever it lowered the priority); then, if a task waits on the mutex,
        only xTaskRemoveFromEventList decides, comparing the woken task with the
        giver's priority *after* disinheritance (tasks.c line 5506, '>'). The
        "yield after disinherit" branch (queue.c line 1062) runs only when no task
        waits. So a holder that drops to its base priority and wakes an equal
        waiter keeps the CPU even if a higher task made ready earlier is waiting
        (it runs at the next tick's time slice or when the giver blocks).
        """
        if m.holder is None:
            self._emit("sem_give_failed", m.name, task.name)
            return False
        if m.holder is not task:
            raise KernelError(f"task {task.name!r} unlocks mutex {m.name!r} held by "
                              f"{m.holder.name!r} (configASSERT in xTaskPriorityDisinherit)")
        m.holder = None
        task.mutexes_held -= 1
        self._emit("mutex_unlock", m.name, task.name)
        # Simplified inheritance (Book §8.3.3): back to the base priority only
        # when the holder has released every mutex (uxMutexesHeld == 0).
        disinherited = task.priority != task.base_priority and task.mutexes_held == 0
        if disinherited:
            self._set_priority(task, task.base_priority)
        if m.waiters:
            switch = self._unblock_from_event(m.waiters)
        else:
            switch = disinherited
        if switch:
            self._pendsv = True          # queueYIELD_IF_USING_PREEMPTION
        return True

    def _disinherit_after_timeout(self, m: Mutex) -> None:
        """vTaskPriorityDisinheritAfterTimeout: only if the holder holds one mutex."""
        holder = m.holder
        if holder is None or holder.mutexes_held != 1:
            return
        target = holder.base_priority
        if m.waiters and m.waiters.tasks[0].event_priority > target:
            target = m.waiters.tasks[0].event_priority
        if holder.priority != target:
            self._set_priority(holder, target)

    # ------------------------------------------------ task notifications

    def _notify(self, name: str, giver: str) -> bool:
        """xTaskGenericNotify(eIncrement): returns 'higher priority woken'.

        Trace name "<task>.notify". For a release="notify" task (the binary
        semaphore replacement, taken with clear_on_exit) a give while a
        notification is already pending is a lost release, as with a full
        binary semaphore.
        """
        task = self.task(name)
        pending = task.notify_value
        task.notify_value = pending + 1
        self._emit("sem_give", f"{name}.notify", giver)
        if task.release == "notify":
            if pending:
                self._emit("release_lost", name)
            else:
                self._release(task)
        if not task.notify_waiting:
            return False
        task.notify_waiting = False
        task.delay_seq = None
        if task.state is READY:
            # Already readied by its timeout, not yet run: listREMOVE_ITEM +
            # prvAddTaskToReadyList move it to the end of its ready list.
            self._ready_remove(task)
            self._ready_insert(task)
        else:
            self._make_ready(task)
        return task.priority > self.current.priority

    def _t_notify_give(self, task: Task, call: NotifyGive) -> bool:
        """xTaskNotifyGive from a task."""
        if self._notify(call.task_name, task.name):
            self._pendsv = True          # taskYIELD_IF_USING_PREEMPTION
        return True

    def _i_notify_give(self, run: IsrRun, call: NotifyGiveFromIsr) -> bool:
        """vTaskNotifyGiveFromISR: returns xHigherPriorityTaskWoken."""
        self._check_syscall_level(run, "notify_give_from_isr")
        woken = self._notify(call.task_name, run.name)
        return self._isr_woken(woken, call.yield_from_isr)

    def _t_notify_take(self, task: Task, call: NotifyTake) -> Any:
        """ulTaskNotifyTake: block only if no notification is pending."""
        if task.release == "notify":
            self._close_job(task)
        if task.notify_value == 0 and call.timeout:
            task.notify_waiting = True
            self._block(task, None, self._deadline(call.timeout))
            task.retry = (self._notify_result, (call.clear_on_exit,))
            return STOP
        return self._notify_result(task, call.clear_on_exit)

    def _notify_result(self, task: Task, clear_on_exit: bool) -> int:
        """The second critical section of ulTaskNotifyTake (no retry loop)."""
        task.notify_waiting = False
        value = task.notify_value
        if value:
            task.notify_value = 0 if clear_on_exit else value - 1
            self._emit("sem_take", f"{task.name}.notify", task.name)
            if task.release == "notify":
                task.in_job = True
        else:
            self._emit("sem_timeout", f"{task.name}.notify", task.name)
        return value

    # ----------------------------------------------------------- ISR API

    def _check_syscall_level(self, run: IsrRun, what: str) -> None:
        if run.nvic_priority < self.config.max_syscall_nvic_priority:
            raise KernelError(
                f"ISR {run.name!r} at NVIC priority {run.nvic_priority} called {what}: only ISRs at "
                f"configMAX_SYSCALL_INTERRUPT_PRIORITY ({self.config.max_syscall_nvic_priority}) "
                "or less urgent may call the FreeRTOS API")

    def _i_give(self, run: IsrRun, call: GiveFromIsr) -> bool:
        """xSemaphoreGiveFromISR: returns xHigherPriorityTaskWoken."""
        self._check_syscall_level(run, "give_from_isr")
        obj = call.obj
        if not isinstance(obj, Semaphore):
            raise KernelError(f"give_from_isr({obj!r}): only semaphores (mutexes are not for ISRs)")
        woken = self._sem_give(obj, run.name)
        return self._isr_woken(bool(woken), call.yield_from_isr)

    def _i_send(self, run: IsrRun, call: SendFromIsr) -> bool:
        """xQueueSendToBackFromISR: returns True if the item was queued."""
        self._check_syscall_level(run, "send_from_isr")
        q = call.obj
        if len(q.items) >= q.length:
            self._give_failed(q, run.name)     # traceQUEUE_SEND_FROM_ISR_FAILED
            return False
        woken = self._queue_put(q, call.item, run.name)
        self._isr_woken(woken, call.yield_from_isr)
        return True

    def _isr_woken(self, woken: bool, yield_from_isr: bool) -> bool:
        if woken:
            # xTaskRemoveFromEventList sets xYieldPending; portYIELD_FROM_ISR pends PendSV.
            self._yield_pending = True
            if yield_from_isr:
                self._pendsv = True
        return woken
