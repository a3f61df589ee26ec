"""The one least-recently-used cache of Facet, bounded by the bytes of its entries (the upload
store, parsed meshes, vertex normals, mesh features, GPU mesh buffers)."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator
from typing import Generic, TypeVar

V = TypeVar("V")


class ByteLRU(Generic[V]):
    """A least-recently-used map bounded by the sum of the entries' byte sizes. Thread-safe.

    ``on_evict(value)`` is called for every entry that leaves (evicted, replaced or cleared), e.g.
    to release GL buffers. ``max_entries`` bounds the count too (None: bytes only). An entry larger
    than ``max_bytes`` is refused, or with ``keep_oversized`` kept alone (the others evicted)."""

    def __init__(
        self,
        max_bytes: int,
        on_evict: Callable[[V], None] | None = None,
        max_entries: int | None = None,
        keep_oversized: bool = False,
    ):
        self.max_bytes = max_bytes
        self.keep_oversized = keep_oversized
        self.max_entries = max_entries
        self.on_evict = on_evict
        self.total = 0
        self.hits = 0
        self.misses = 0
        self._items: OrderedDict[Hashable, tuple[V, int]] = OrderedDict()
        self._lock = threading.RLock()

    def get(self, key: Hashable) -> V | None:
        with self._lock:
            item = self._items.get(key)
            if item is None:
                self.misses += 1
                return None
            self.hits += 1
            self._items.move_to_end(key)
            return item[0]

    def put(self, key: Hashable, value: V, nbytes: int) -> bool:
        """Store ``value``; evicts the oldest entries to fit. An entry over the whole bound is not
        kept (False)."""
        with self._lock:
            if key in self._items:
                self._drop(key)
            if nbytes > self.max_bytes and not self.keep_oversized:
                return False
            self._items[key] = (value, nbytes)
            self.total += nbytes
            while len(self._items) > 1 and (
                self.total > self.max_bytes
                or (self.max_entries is not None and len(self._items) > self.max_entries)
            ):
                self._drop(next(iter(self._items)))
            return True

    def get_or_make(self, key: Hashable, make: Callable[[], V], size: Callable[[V], int]) -> V:
        """The cached value, or ``make()`` stored under ``size(value)`` bytes."""
        value = self.get(key)
        if value is None:
            value = make()
            self.put(key, value, size(value))
        return value

    def _drop(self, key: Hashable) -> None:
        value, size = self._items.pop(key)
        self.total -= size
        if self.on_evict is not None:
            self.on_evict(value)

    def clear(self) -> None:
        with self._lock:
            while self._items:
                self._drop(next(iter(self._items)))

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def values(self) -> list[V]:
        with self._lock:
            return [v for v, _ in self._items.values()]

    def items(self) -> Iterator[tuple[Hashable, V]]:
        with self._lock:
            snapshot = [(k, v) for k, (v, _) in self._items.items()]
        return iter(snapshot)
