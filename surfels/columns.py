"""Per-particle columns of a ``ParticleSystem`` (``Columns``, a base of it): arrays a
tool registers on a system that follow its particle set, so the tool keeps no indices in
step by hand (README "Architecture")."""

from __future__ import annotations

import numpy as np

from .errors import ValidationError


_NONE: dict = {}  # the columns_state of a system without columns (never written into)


class Columns:
    """``ParticleSystem``'s registered columns: ``remove`` drops their removed rows, every
    append fills theirs (``ParticleSystem._append_rows`` and ``assign`` call in)."""

    def add_column(self, name: str, values, fill=0) -> None:
        """Register a per-particle column: (N, ...) ``values`` that follow the particle set
        (a tool's labels or marks, no bookkeeping of its own): ``remove`` drops the removed
        rows, every append (``add``, ``extend``, ``append_one``; ``assign``: all rows) adds
        rows by ``fill``, a value or ``fill(system, positions) -> (K, ...)`` rows called
        before the K new particles at ``positions`` (K, 3) join. Not copied by ``copy`` /
        ``subset``; ``columns_state`` is what a snapshot keeps."""
        values = np.asarray(values)
        if values.shape[:1] != (self.n,):
            raise ValidationError(f"column {name!r} needs {self.n} rows, got {values.shape}")
        self._columns()[name] = [values, fill]

    def column(self, name: str) -> np.ndarray | None:
        """The values of column ``name`` (None when not registered)."""
        entry = self._columns().get(name)
        return None if entry is None else entry[0]

    def set_column(self, name: str, values) -> None:
        """New values (N, ...) for the registered column ``name``, same fill."""
        self.add_column(name, values, self._columns()[name][1])

    def drop_column(self, name: str) -> None:
        self._columns().pop(name, None)

    def columns_state(self) -> dict:
        """The columns by reference, for a snapshot (``set_columns_state`` puts them back;
        their arrays are replaced, never written into)."""
        cols = self.__dict__.get("_cols")
        return {k: tuple(v) for k, v in cols.items()} if cols else _NONE

    def set_columns_state(self, state: dict) -> None:
        self.__dict__["_cols"] = {k: list(v) for k, v in state.items()}

    def _columns(self) -> dict:
        return self.__dict__.setdefault("_cols", {})

    def _append_columns(self, positions, start: int, total: int) -> None:
        """Rows start..total of every column, by its fill, before the particles join."""
        for key, entry in self.__dict__["_cols"].items():
            values, fill = entry
            rows = fill(self, positions) if callable(fill) else fill
            entry[0] = self._grow("col:" + key, values, rows, start, total)


class NearestRows:
    """A column's fill: each new particle takes the row of the nearest particle already
    in the system (zeros in an empty one). Picklable (a system travels to batch workers).

    Args:
        name: the column's name.
    """

    def __init__(self, name: str):
        self.name = name

    def __call__(self, system, positions: np.ndarray) -> np.ndarray:
        values = system.column(self.name)
        if system.n == 0 or values[0].size == 0:
            return np.zeros((len(positions),) + values.shape[1:], dtype=values.dtype)
        from scipy.spatial import cKDTree

        return values[cKDTree(system.positions).query(positions)[1]]
