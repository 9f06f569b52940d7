"""A small thread-safe least-recently-used memo for the engine's content-keyed tables.

Response banks, factor tables and stacked libraries do not depend on the recording, so
a worker that segments many recordings with one library builds them once. Keys are
content digests (bytes or tuples of them); an empty or ``None`` key is never stored.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class Memo(Generic[V]):
    """At most ``size`` values, the least recently used dropped first."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[Hashable, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable | None) -> V | None:
        """The value under ``key`` (now the most recent), or None."""
        if not key:
            return None
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
            return hit

    def put(self, key: Hashable | None, value: V) -> None:
        """Store ``value`` under ``key`` (a falsy key stores nothing)."""
        if not key:
            return
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def clear(self) -> None:
        """Drop everything."""
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)
