"""State counting by SimHash, the hash of #-Exploration (Tang et al. 2017, "#Exploration: A Study of Count-Based
Exploration for Deep Reinforcement Learning"; thesis Figs 3.12 and 3.14's "#-Exploration" baseline).

A state is mapped to its preprocessed vector g(s) ∈ R^D by the caller (pixels, the ant's state, ...); this module
hashes vectors: φ(s) = sgn(A g(s)) ∈ {−1, 1}^k with A a fixed k × D matrix of i.i.d. N(0, 1) entries drawn once from
the caller's generator, so nearby vectors (a small angle between them) share a code and k sets the granularity.
``SimHashCounter`` keeps the hash table: one *cell* per distinct code seen, numbered in order of first visit, with
its visit count n(φ(s)). ``count_bonus`` is Tang et al.'s reward bonus β / sqrt(n(φ(s))).

Choices: sgn(0) counts as +1 (a measure-zero tie under a Gaussian A); codes are stored bit-packed (k / 8 bytes);
counts are of visits, so they only ever grow, whatever a replay buffer later forgets.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def count_bonus(counts: np.ndarray, scale: float) -> np.ndarray:
    """Tang et al.'s bonus ``scale`` / sqrt(n) of visit counts n >= 1, float64 (n,)."""
    counts = np.asarray(counts)
    if np.any(counts < 1):
        raise ValueError("the bonus is defined for visited cells only: every count must be >= 1")
    return float(scale) / np.sqrt(counts.astype(np.float64))


class SimHashCounter:
    """Visit counts of SimHash cells of ``input_dim``-vectors, with a ``code_bits`` × ``input_dim`` Gaussian
    projection drawn from ``rng`` at construction."""

    def __init__(self, input_dim: int, code_bits: int, rng: np.random.Generator) -> None:
        for name, value in (("input_dim", input_dim), ("code_bits", code_bits)):
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.input_dim, self.code_bits = int(input_dim), int(code_bits)
        self.projection = rng.standard_normal((self.code_bits, self.input_dim))
        self._cell_of_code: dict[bytes, int] = {}
        self._codes = np.zeros((0, (self.code_bits + 7) // 8), dtype=np.uint8)  # row c: the code of cell c
        self._counts = np.zeros(0, dtype=np.int64)

    @property
    def num_cells(self) -> int:
        """Distinct codes seen so far."""
        return len(self._counts)

    @property
    def total_visits(self) -> int:
        return int(self._counts.sum())

    def codes(self, vectors: np.ndarray) -> np.ndarray:
        """φ of each row of ``vectors`` (n, input_dim), bit-packed: (n, ⌈code_bits / 8⌉) uint8."""
        vectors = np.asarray(vectors, dtype=np.float64)
        if vectors.ndim != 2 or vectors.shape[1] != self.input_dim:
            raise ValueError(f"vectors must have shape (n, {self.input_dim}), got {vectors.shape}")
        return np.packbits(vectors @ self.projection.T >= 0.0, axis=1)

    def observe(self, vectors: np.ndarray) -> np.ndarray:
        """Count one visit for each row of ``vectors``; returns their cells (n,) int64 (new codes get new cells)."""
        cells = np.empty(len(vectors), dtype=np.int64)
        new_codes = []
        for index, code in enumerate(self.codes(vectors)):
            key = code.tobytes()
            cell = self._cell_of_code.get(key)
            if cell is None:
                cell = self._cell_of_code[key] = len(self._cell_of_code)
                new_codes.append(code)
            cells[index] = cell
        if new_codes:
            self._codes = np.concatenate([self._codes, np.asarray(new_codes)])
            self._counts = np.concatenate([self._counts, np.zeros(len(new_codes), dtype=np.int64)])
        np.add.at(self._counts, cells, 1)
        return cells

    def counts_of_cells(self, cells: np.ndarray) -> np.ndarray:
        """n of cells returned by ``observe``, (n,) int64."""
        cells = np.asarray(cells, dtype=np.int64)
        if np.any((cells < 0) | (cells >= self.num_cells)):
            raise ValueError(f"cells must be in [0, {self.num_cells}), the cells seen so far")
        return self._counts[cells]

    def counts(self, vectors: np.ndarray) -> np.ndarray:
        """n(φ(v)) of each row of ``vectors`` without counting a visit (0 for a code never seen), (n,) int64."""
        cells = [self._cell_of_code.get(code.tobytes(), -1) for code in self.codes(vectors)]
        return np.asarray([self._counts[cell] if cell >= 0 else 0 for cell in cells], dtype=np.int64)

    def state_dict(self) -> dict[str, Any]:
        return {"projection": self.projection.copy(), "codes": self._codes.copy(), "counts": self._counts.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        projection, codes, counts = (np.asarray(state[key]) for key in ("projection", "codes", "counts"))
        if projection.shape != self.projection.shape:
            raise ValueError(
                f"hash state has a projection of shape {projection.shape}, expected {self.projection.shape}"
            )
        if codes.shape != (len(counts), self._codes.shape[1]) or counts.ndim != 1:
            raise ValueError(
                f"hash state needs codes (cells, {self._codes.shape[1]}) and counts (cells,), got "
                f"{codes.shape} and {counts.shape}"
            )
        self.projection = projection.astype(np.float64)
        self._codes, self._counts = codes.astype(np.uint8), counts.astype(np.int64)
        self._cell_of_code = {code.tobytes(): cell for cell, code in enumerate(self._codes)}
