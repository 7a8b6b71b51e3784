"""A binary min-heap on two parallel arrays (float keys, int64 nodes), for the compiled planners (numba).

The caller owns the arrays and the size. The plain pair (:func:`sift_up`, :func:`replace_root`) serves the wavefront,
which pushes a cell again when its key drops; the indexed pair (``*_indexed``) also keeps ``pos[node]`` at
``tag | (slot + 1)`` for every node it moves, so that A* can find and decrease an open node's key (``tag`` holds a
query number in the high bits). Two pairs, not one, because the wavefront is faster without the index
(docs/classical.md).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def sift_up(keys: np.ndarray, nodes: np.ndarray, k: int, key: float, node: int) -> None:
    """Put (``key``, ``node``) into slot ``k`` (a new last slot) and move it up to where it belongs."""
    while k > 0:
        p = (k - 1) >> 1
        if key < keys[p]:
            keys[k] = keys[p]
            nodes[k] = nodes[p]
            k = p
        else:
            break
    keys[k] = key
    nodes[k] = node


@njit(cache=True)
def replace_root(keys: np.ndarray, nodes: np.ndarray, size: int) -> None:
    """Remove the root of a heap that had ``size + 1`` entries (read ``keys[0]``, ``nodes[0]`` first, and
    decrement the size before the call): the last entry, at slot ``size``, moves down from the root."""
    if size <= 0:
        return
    lk = keys[size]
    ln = nodes[size]
    k = 0
    while True:
        c1 = 2 * k + 1
        if c1 >= size:
            break
        m = c1
        if c1 + 1 < size and keys[c1 + 1] < keys[c1]:
            m = c1 + 1
        if keys[m] < lk:
            keys[k] = keys[m]
            nodes[k] = nodes[m]
            k = m
        else:
            break
    keys[k] = lk
    nodes[k] = ln


@njit(cache=True)
def sift_up_indexed(
    keys: np.ndarray, nodes: np.ndarray, k: int, key: float, node: int, pos: np.ndarray, tag: int
) -> None:
    """:func:`sift_up` that records each moved node's slot in ``pos``; ``k`` may also be the slot of a node whose
    key decreased."""
    while k > 0:
        p = (k - 1) >> 1
        if key < keys[p]:
            keys[k] = keys[p]
            nodes[k] = nodes[p]
            pos[nodes[k]] = tag | (k + 1)
            k = p
        else:
            break
    keys[k] = key
    nodes[k] = node
    pos[node] = tag | (k + 1)


@njit(cache=True)
def replace_root_indexed(keys: np.ndarray, nodes: np.ndarray, size: int, pos: np.ndarray, tag: int) -> None:
    """:func:`replace_root` that records each moved node's slot in ``pos`` (the caller marks the root closed)."""
    if size <= 0:
        return
    lk = keys[size]
    ln = nodes[size]
    k = 0
    while True:
        c1 = 2 * k + 1
        if c1 >= size:
            break
        m = c1
        if c1 + 1 < size and keys[c1 + 1] < keys[c1]:
            m = c1 + 1
        if keys[m] < lk:
            keys[k] = keys[m]
            nodes[k] = nodes[m]
            pos[nodes[k]] = tag | (k + 1)
            k = m
        else:
            break
    keys[k] = lk
    nodes[k] = ln
    pos[ln] = tag | (k + 1)
