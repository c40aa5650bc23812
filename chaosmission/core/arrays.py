"""Array idioms the pipeline's stages share: runs of equal values, concatenated integer
ranges, distinct integers, the few smallest values. Each gives what the loop (or the
sort) it replaces would, without one."""

from __future__ import annotations

import numpy as np


def run_heads(values: np.ndarray) -> np.ndarray:
    """Where each run of equal consecutive ``values`` begins (a mask)."""
    heads = np.ones(len(values), dtype=bool)
    heads[1:] = values[1:] != values[:-1]
    return heads


def run_tails(values: np.ndarray) -> np.ndarray:
    """Where each run of equal consecutive ``values`` ends (a mask)."""
    tails = np.ones(len(values), dtype=bool)
    tails[:-1] = values[1:] != values[:-1]
    return tails


def ranges(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The integers starts[k], starts[k] + 1, ... (counts[k] of them) for every k, one
    after the other: (each one's k, the integer)."""
    counts = np.asarray(counts, dtype=np.int64)
    owner = np.repeat(np.arange(len(counts)), counts)
    offsets = np.cumsum(counts) - counts
    return owner, np.arange(counts.sum()) + np.repeat(starts - offsets, counts)


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """np.unique of an integer array by sorting: numpy's hash table costs several times
    more, both on the few nodes of a search's frontier and on a million cells."""
    ordered = np.sort(values, axis=None)
    return ordered[run_heads(ordered)]


def smallest_first(values: np.ndarray, count: int) -> np.ndarray:
    """``np.argsort(values, kind="stable")[:count]`` (no NaN in ``values``) without sorting
    them all: a partition finds the count-th smallest, and only the values up to it, ties
    included, are sorted."""
    if count >= len(values):
        return np.argsort(values, kind="stable")
    bound = np.partition(values, count - 1)[count - 1]
    few = np.flatnonzero(values <= bound)
    return few[np.argsort(values[few], kind="stable")[:count]]
