"""A least-recently-used map bounded by bytes (the upload store and each worker's parsed meshes)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterator
from typing import Generic, TypeVar

V = TypeVar("V")


class ByteLRU(Generic[V]):
    """A least-recently-used map bounded by the sum of the entries' byte sizes (not thread-safe)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self.total = 0
        self._items: OrderedDict[str, tuple[V, int]] = OrderedDict()

    def get(self, key: str) -> V | None:
        item = self._items.get(key)
        if item is None:
            return None
        self._items.move_to_end(key)
        return item[0]

    def put(self, key: str, value: V, nbytes: int) -> bool:
        """Store ``value``; evicts the oldest entries to fit. An entry over the whole bound is not kept."""
        if key in self._items:
            self.total -= self._items.pop(key)[1]
        if nbytes > self.max_bytes:
            return False
        self._items[key] = (value, nbytes)
        self.total += nbytes
        while self.total > self.max_bytes:
            _, (_, size) = self._items.popitem(last=False)
            self.total -= size
        return True

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def items(self) -> Iterator[tuple[str, V]]:
        return ((k, v) for k, (v, _) in self._items.items())
