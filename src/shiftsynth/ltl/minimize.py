"""Graph algorithms on complete deterministic automata (arrays, no per-edge loops).

``delta`` is an ``(n_states, n_letters)`` successor array and ``marks`` an
array of the same shape (acceptance bits, or ``1 << priority`` for parity).
Emptiness per state (which states have no accepting run) and Moore's
partition refinement are computed on strongly connected components
(``scipy.sparse.csgraph`` for large automata, dense boolean reachability for small ones).

References
----------
E. F. Moore, "Gedanken-experiments on sequential machines", 1956 (partition
refinement); R. Tarjan, "Depth-first search and linear graph algorithms", 1972.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cyclic_edges", "live_states", "minimize", "reachable_order"]


#: automata up to this many states use dense boolean reachability (no scipy.sparse import, 0.05 s at start-up)
SMALL = 256


def _graph(src: np.ndarray, dst: np.ndarray, n: int):
    from scipy.sparse import coo_array  # scipy.sparse costs 0.5 s to import: only for large automata

    return coo_array((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(n, n)).tocsr()


def _closure(src: np.ndarray, dst: np.ndarray, n: int) -> np.ndarray:
    """Dense ``R[i, j]``: a path of length >= 1 leads from i to j (repeated squaring, log2(n) products)."""
    R = np.zeros((n, n), dtype=np.float32)
    R[src, dst] = 1.0
    while True:
        nxt = np.minimum(R + R @ R, 1.0)  # counts stay below 2^24: exact in float32 for n <= SMALL
        if np.array_equal(nxt, R):
            return R > 0
        R = nxt


def _strong_components(src: np.ndarray, dst: np.ndarray, n: int) -> np.ndarray:
    """A label per state, equal exactly for states of one strongly connected component."""
    if n > SMALL:
        from scipy.sparse.csgraph import connected_components

        return connected_components(_graph(src, dst, n), directed=True, connection="strong")[1]
    R = _closure(src, dst, n)
    same = (R & R.T) | np.eye(n, dtype=bool)
    return np.argmax(same, axis=1)  # the least state of the component


def _reached_from(src: np.ndarray, dst: np.ndarray, n: int, root: int) -> np.ndarray:
    """Indices of the states reachable from ``root`` (itself included)."""
    if n > SMALL:
        from scipy.sparse.csgraph import breadth_first_order

        return breadth_first_order(_graph(src, dst, n), root, directed=True, return_predecessors=False)
    hit = _closure(src, dst, n)[root]
    hit[root] = True
    return np.flatnonzero(hit)


def cyclic_edges(delta: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Return which kept edges lie on a cycle made of kept edges only.

    Parameters
    ----------
    delta : ndarray of int, shape (n_states, n_letters)
    keep : ndarray of bool, shape (n_states, n_letters)

    Returns
    -------
    ndarray of bool, shape (n_states, n_letters)
    """
    n = delta.shape[0]
    q, a = np.nonzero(keep)
    t = delta[q, a]
    comp = _strong_components(q, t, n)
    out = np.zeros(delta.shape, dtype=bool)
    out[q, a] = comp[q] == comp[t]
    return out


def _backward(delta: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """States that can reach a state in ``targets`` (bool mask)."""
    n = delta.shape[0]
    if not targets.any():
        return np.zeros(n, dtype=bool)
    q = np.repeat(np.arange(n), delta.shape[1])
    src = np.concatenate([delta.reshape(-1), np.full(int(targets.sum()), n)])
    dst = np.concatenate([q, np.flatnonzero(targets)])
    order = _reached_from(src, dst, n + 1, n)
    out = np.zeros(n + 1, dtype=bool)
    out[order] = True
    return out[:n]


def live_states(delta: np.ndarray, marks: np.ndarray, kind: str, n_sets: int) -> np.ndarray:
    """Return the states from which some run is accepting.

    Parameters
    ----------
    delta : ndarray of int, shape (n_states, n_letters)
    marks : ndarray of uint32, shape (n_states, n_letters)
    kind : str
        One of :data:`shiftsynth.core.automaton.KINDS`.
    n_sets : int

    Returns
    -------
    ndarray of bool, shape (n_states,)
    """
    n = delta.shape[0]
    good = np.zeros(n, dtype=bool)
    everything = np.ones(delta.shape, dtype=bool)
    if kind in ("safety", "buchi", "generalized-buchi"):
        full = (1 << n_sets) - 1
        cyc = cyclic_edges(delta, everything)
        q, a = np.nonzero(cyc)
        comp = _strong_components(q, delta[q, a], n)
        seen = np.zeros(n, dtype=np.int64)
        np.bitwise_or.at(seen, comp[q], marks[q, a].astype(np.int64))
        ok = seen == full
        good[q] = ok[comp[q]]
    elif kind == "co-buchi":
        cyc = cyclic_edges(delta, (marks & 1) == 0)
        good[np.nonzero(cyc)[0]] = True
    else:
        prio = _priority(marks)
        for p in range(0, n_sets, 2):
            cyc = cyclic_edges(delta, prio <= p)
            good[np.nonzero(cyc & (prio == p))[0]] = True  # a cycle whose largest priority is p
    return _backward(delta, good)


def _priority(marks: np.ndarray) -> np.ndarray:
    m = marks.astype(np.uint64)
    out = np.zeros(marks.shape, dtype=np.int64)
    for b in range(32):
        out[(m >> np.uint64(b)) & np.uint64(1) == 1] = b
    return out


def reachable_order(delta: np.ndarray, initial: int) -> np.ndarray:
    """States reachable from ``initial`` in breadth-first order (letters ascending)."""
    n, _L = delta.shape
    index = np.full(n, -1, dtype=np.int64)
    index[initial] = 0
    order = [initial]
    head = 0
    while head < len(order):
        row = delta[order[head]]
        head += 1
        new = row[index[row] < 0]
        if new.size:
            _, first = np.unique(new, return_index=True)
            for t in new[np.sort(first)].tolist():
                index[t] = len(order)
                order.append(t)
    return np.array(order, dtype=np.int64)


def minimize(delta: np.ndarray, signature: np.ndarray, initial: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Merge states that no sequence of letters distinguishes (Moore).

    Two states are merged iff every word gives equal ``signature`` rows along
    the way; with the acceptance marks as signature the quotient accepts the
    same language. The result is restricted to reachable states and numbered
    in breadth-first order from the initial state.

    Parameters
    ----------
    delta : ndarray of int, shape (n_states, n_letters)
    signature : ndarray, shape (n_states, n_letters) or (n_states, m)
        What must agree between merged states (marks, priorities, flags).
    initial : int

    Returns
    -------
    delta : ndarray of int32, shape (n_classes, n_letters)
    cls : ndarray of int, shape (n_states,)
        Class (new state) of each old state; -1 for unreachable ones.
    initial : int
        Always 0.
    """
    order = reachable_order(delta, initial)
    sub = np.full(delta.shape[0], -1, dtype=np.int64)
    sub[order] = np.arange(order.size)
    d = sub[delta[order]]
    sig = np.asarray(signature)[order].reshape(order.size, -1)
    _, cls = np.unique(sig, axis=0, return_inverse=True)
    cls = cls.reshape(-1)
    k = int(cls.max()) + 1
    while True:
        key = np.column_stack([cls, cls[d]])
        _, new = np.unique(key, axis=0, return_inverse=True)
        new = new.reshape(-1)
        k_new = int(new.max()) + 1
        cls = new
        if k_new == k:
            break
        k = k_new
    # renumber classes by first occurrence in BFS order, then re-BFS the quotient
    reps = np.unique(cls, return_index=True)[1]
    qdelta = cls[d[reps]]
    qorder = reachable_order(qdelta, int(cls[0]))
    ren = np.full(k, -1, dtype=np.int64)
    ren[qorder] = np.arange(qorder.size)
    out = ren[qdelta[qorder]].astype(np.int32)
    full = np.full(delta.shape[0], -1, dtype=np.int64)
    full[order] = ren[cls]
    return out, full, 0
