"""Controller-only synthesis against a nondeterministic Büchi automaton: emptiness via SCCs, with a lasso.

When only the controller chooses, a specification given by a nondeterministic
Büchi automaton (reading ``out(x) | mode(a)`` on the step from ``x`` under ``a``) (any LTL formula, :func:`shiftsynth.ltl.translate` with
``deterministic=False``) is realizable from a shift state iff the product graph
has a path from ``(p0, x)`` to a non-trivial strongly connected component that
contains an accepting edge. The lasso (prefix, cycle) through that edge is the
schedule. The product is explicit (CSR, scipy.sparse.csgraph); this is for
small and medium problems.

References
----------
C. Courcoubetis, M. Vardi, P. Wolper, M. Yannakakis, "Memory-efficient algorithms
for the verification of temporal properties", FMSD 1(2/3), 1992 (the emptiness
check; here by Tarjan's SCCs as implemented in scipy).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from shiftsynth.core.abstraction import Abstraction
from shiftsynth.core.automaton import NondeterministicBuchi
from shiftsynth.core.strategy import Schedule
from shiftsynth.errors import UnsupportedError
from shiftsynth.solvers.product import mode_letters, output_letters

__all__ = ["LassoResult", "nba_emptiness"]


@dataclass(frozen=True)
class LassoResult:
    """Outcome of the emptiness check.

    Parameters
    ----------
    nonempty : bool
        Some input sequence satisfies the specification from some shift state.
    schedule : Schedule or None
        Inputs of the lasso (prefix, period).
    x0 : int or None
        The shift state the lasso starts from.
    winning : ndarray of bool, shape (n_x,)
        Shift states from which an accepting lasso exists.
    info : dict
    """

    nonempty: bool
    schedule: Schedule | None
    x0: int | None
    winning: np.ndarray
    info: dict


def _product_graph(ab: Abstraction, nba):
    L, n_x = ab.n_letters, ab.n_states
    out = output_letters(ab, nba.prop_names).astype(np.int64)
    mode = mode_letters(ab, nba.prop_names).astype(np.int64)
    n_p = nba.n_states
    if n_p * n_x * L * max(1, nba.n_transitions // max(n_p * nba.n_letters, 1) + 1) > 3 * 10**7:
        raise UnsupportedError(f"the explicit product with a nondeterministic automaton has about {n_p * n_x * L:,} edges; too many")
    R = n_x // L
    src, dst, acc, letter = [], [], [], []
    x = np.arange(n_x, dtype=np.int64)
    for a in range(L):
        xn = (x % R) * L + a
        rows_l = out | mode[a]  # the edge from x under a reads out(x) | mode(a)
        for p in range(n_p):
            row = p * nba.n_letters + rows_l  # NBA CSR row per (p, letter)
            lo, hi = nba.indptr[row], nba.indptr[row + 1]
            cnt = hi - lo
            if not cnt.any():
                continue
            rep = np.repeat(np.arange(n_x), cnt)
            offs = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            e = lo[rep] + offs
            src.append(p * n_x + rep)
            dst.append(nba.targets[e] * n_x + xn[rep])
            acc.append(nba.accepting[e])
            letter.append(np.full(len(e), a))
    n = n_p * n_x
    if not src:
        return n, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros(0, np.int64)
    return n, np.concatenate(src), np.concatenate(dst), np.concatenate(acc), np.concatenate(letter)


def _path(indptr, indices, letters_by_edge, start_nodes, goal, allowed=None):
    """BFS from a set of nodes to ``goal``; returns (start node, list of letters) or None."""
    n = len(indptr) - 1
    # a virtual source (index n) with edges to the start nodes
    ip = np.concatenate([indptr, [indptr[-1] + len(start_nodes)]])
    ix = np.concatenate([indices, start_nodes])
    lt = np.concatenate([letters_by_edge, np.full(len(start_nodes), -1)])
    if allowed is not None:
        keep = np.concatenate([allowed[indices], np.ones(len(start_nodes), bool)])
        ix = np.where(keep, ix, n)  # disallowed edges lead to the virtual source (never useful)
    import scipy.sparse as sp  # imported when a lasso is searched (0.05 s at start-up otherwise)
    from scipy.sparse.csgraph import breadth_first_order

    G = sp.csr_array((np.ones(len(ix)), ix, ip), shape=(n + 1, n + 1))
    _order, pred = breadth_first_order(G, n, directed=True, return_predecessors=True)
    if pred[goal] < 0 and goal != n:
        return None
    nodes = [goal]
    while nodes[-1] != n:
        nodes.append(int(pred[nodes[-1]]))
    nodes.reverse()  # n, start, ..., goal
    out = []
    for u, v in itertools.pairwise(nodes[1:]):
        row = slice(ip[u], ip[u + 1])
        k = int(np.flatnonzero(ix[row] == v)[0])
        out.append(int(lt[row][k]))
    return nodes[1], out


def nba_emptiness(ab: Abstraction, nba: NondeterministicBuchi, *, x0: int | None = None) -> LassoResult:
    """Find an accepting lasso of the product of a (controller-only) abstraction with an NBA.

    Parameters
    ----------
    ab : Abstraction
        Without adversarial modes.
    nba : NondeterministicBuchi
    x0 : int, optional
        Build the lasso from this shift state (when it is winning).

    Returns
    -------
    LassoResult
    """
    if ab.shift.n_adversarial:
        raise UnsupportedError(
            "a nondeterministic automaton can only be used when the controller alone resolves choices "
            "(no adversarial modes); the formula needs a deterministic automaton for a game"
        )
    n_x = ab.n_states
    n, src, dst, acc, letter = _product_graph(ab, nba)
    import scipy.sparse as sp  # imported when a lasso is searched (0.05 s at start-up otherwise)
    from scipy.sparse.csgraph import connected_components

    G = sp.csr_array((np.ones(len(src)), (src, dst)), shape=(n, n))
    n_comp, comp = connected_components(G, directed=True, connection="strong")
    internal = comp[src] == comp[dst]
    good_comp = np.zeros(n_comp, bool)
    good_comp[comp[src[internal & acc]]] = True
    # non-trivial: an accepting internal edge makes the component non-trivial by itself
    good_nodes = good_comp[comp]
    # nodes that can reach a good component: reverse reachability
    Gr = sp.csr_array((np.ones(len(src)), (dst, src)), shape=(n, n))
    reach = good_nodes.copy()
    frontier = np.flatnonzero(good_nodes)
    while frontier.size:
        nxt = Gr[frontier].indices if frontier.size else np.zeros(0, np.int64)
        nxt = np.unique(nxt)
        nxt = nxt[~reach[nxt]]
        reach[nxt] = True
        frontier = nxt
    init_p = np.asarray(nba.initial, np.int64)
    winning = np.zeros(n_x, bool)
    for p in init_p:
        winning |= reach[p * n_x : (p + 1) * n_x]
    info = {"product_states": int(n), "product_edges": len(src), "components": int(n_comp)}
    if not winning.any():
        return LassoResult(False, None, None, winning, info)
    # lasso: an accepting internal edge u -> v of a good component, a path from an initial node to u,
    # and a path v -> u inside the component
    order = np.argsort(src, kind="stable")
    indptr = np.searchsorted(src[order], np.arange(n + 1))
    idx, lts = dst[order], letter[order]
    k = int(np.flatnonzero(internal & acc)[0])
    u, v, a_uv = int(src[k]), int(dst[k]), int(letter[k])
    if x0 is not None and winning[x0]:
        starts = np.array([p * n_x + int(x0) for p in init_p])
    else:
        starts = np.concatenate([p * n_x + np.arange(n_x) for p in init_p])
    head = _path(indptr, idx, lts, starts, u)
    if head is None:  # u unreachable from the initial nodes: pick an accepting edge that is reachable
        cand = np.flatnonzero(internal & acc)
        for k in cand:
            u, v, a_uv = int(src[k]), int(dst[k]), int(letter[k])
            head = _path(indptr, idx, lts, starts, u)
            if head is not None:
                break
    start, prefix = head
    in_comp = comp == comp[u]
    back = _path(indptr, idx, lts, np.array([v]), u, allowed=in_comp) if v != u else (v, [])
    cycle = [a_uv, *back[1]]
    sched = Schedule(np.array(prefix, np.int64), np.array(cycle, np.int64), ab.letter_names)
    return LassoResult(True, sched, int(start % n_x), winning, info)
