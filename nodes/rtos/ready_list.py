"""One priority's ready list: FreeRTOS's circular ``xLIST`` with its moving ``pxIndex``.

FreeRTOS keeps the tasks of one priority in a circular doubly linked list that
also holds an end marker (``xListEnd``), and a cursor ``pxIndex`` that starts on
the marker. Three operations decide every tie between equal priorities, and this
class reproduces them literally (reference/rtos.md §0.2, §1.2):

- ``insert_end`` = ``listINSERT_END``: the new item goes just *before*
  ``pxIndex``, so it is the last one the cursor reaches;
- ``next`` = ``listGET_OWNER_OF_NEXT_ENTRY``: the cursor moves forward one item,
  skipping the end marker, and the item it lands on is selected;
- ``remove`` = ``uxListRemove``: removing the item under the cursor moves the
  cursor back to the previous item (possibly the end marker).

The consequence a test pins down: a task preempted by a higher priority stays
under the cursor, so when the higher task blocks, ``next`` selects the task after
it: the preempted task loses its turn.

Representation: ``items`` is the circle read from the item after the end marker;
``index`` is the cursor as a position in ``items``, -1 meaning the end marker.
"""

from __future__ import annotations

from typing import Any


class ReadyList:
    __slots__ = ("items", "index")

    def __init__(self) -> None:
        self.items: list[Any] = []
        self.index = -1

    def insert_end(self, item: Any) -> None:
        """listINSERT_END: place ``item`` just before the cursor."""
        i = self.index
        if i < 0:
            # Before the end marker = after the last item.
            self.items.append(item)
        else:
            self.items.insert(i, item)
            self.index = i + 1

    def remove(self, item: Any) -> None:
        """uxListRemove: unlink ``item``; the cursor steps back if it was on it."""
        items = self.items
        j = next(n for n, x in enumerate(items) if x is item)
        if j <= self.index:
            self.index -= 1
        del items[j]

    def next(self) -> Any:
        """listGET_OWNER_OF_NEXT_ENTRY: advance the cursor (skip the end marker)."""
        i = self.index + 1
        if i >= len(self.items):
            i = 0
        self.index = i
        return self.items[i]

    def __len__(self) -> int:
        return len(self.items)
