"""Growable column arrays: a tracker's per-hit numbers without a Python object per hit."""

from __future__ import annotations

import numpy as np


class ColumnBuffer:
    """Named numpy columns that grow by doubling. ``extend(n)`` makes room for n more rows and
    gives the slice to fill in each column of ``data``; ``columns()`` gives the filled part. A
    column is declared by a dtype, or ``(dtype, width)`` for a 2-D column."""

    def __init__(self, initial: int = 1024, **columns):
        self.size = 0
        self.data: dict[str, np.ndarray] = {}
        for name, spec in columns.items():
            dtype, width = spec if isinstance(spec, tuple) else (spec, None)
            self.data[name] = np.zeros((initial,) if width is None else (initial, width), dtype=dtype)
        self._capacity = initial

    def extend(self, n: int) -> slice:
        start, end = self.size, self.size + n
        if end > self._capacity:
            self._capacity = max(end, 2 * self._capacity)
            for name, column in self.data.items():
                grown = np.zeros((self._capacity, *column.shape[1:]), dtype=column.dtype)
                grown[:start] = column[:start]
                self.data[name] = grown
        self.size = end
        return slice(start, end)

    def columns(self) -> dict[str, np.ndarray]:
        return {name: column[: self.size] for name, column in self.data.items()}

    @property
    def nbytes(self) -> int:
        return sum(c.nbytes for c in self.data.values())

    @property
    def bytes_per_row(self) -> int:
        return sum(c.itemsize * (c.shape[1] if c.ndim == 2 else 1) for c in self.data.values())
