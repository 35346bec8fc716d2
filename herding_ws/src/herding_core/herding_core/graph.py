"""Approach 2's communication graph: named and explicit graphs, the range limit, connected
pieces, and the consensus weights of Algorithm 1. Every dog sees the same poses, so every dog
derives the same graph from them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from herding_core.scenario import Scenario


def complete_graph(n: int) -> np.ndarray:
    return ~np.eye(n, dtype=bool)


def components(adj: np.ndarray, alive: np.ndarray | None = None) -> list[list[int]]:
    """The connected pieces of the graph of the live dogs (each a sorted list of dog indices)."""
    n = adj.shape[0]
    live = np.ones(n, dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    seen = ~live
    pieces = []
    for k in range(n):
        if seen[k]:
            continue
        piece, todo = [], [k]
        seen[k] = True
        while todo:
            i = todo.pop()
            piece.append(i)
            for j in np.flatnonzero(adj[i] & ~seen):
                seen[j] = True
                todo.append(int(j))
        pieces.append(sorted(piece))
    return pieces


def connected(adj: np.ndarray) -> bool:
    return len(components(adj)) <= 1


def metropolis_weights(adjacency: np.ndarray) -> np.ndarray:
    """Doubly stochastic consensus weights on a communication graph, own weight included.

    w_kr = 1 / (1 + max(deg_k, deg_r)) for neighbours, w_kk = 1 - sum of the others. (The
    paper's averaging step, (1/n_D) over the others only, is not a consensus step: its rows do
    not sum to one, and the literal version does not converge.) On a graph in pieces the
    weights are block diagonal: each piece averages on its own.
    """
    adj = np.asarray(adjacency, dtype=bool)
    if adj.shape[0] != adj.shape[1] or np.any(adj != adj.T):
        raise ValueError("communication graph must be a symmetric adjacency matrix")
    adj = adj & ~np.eye(adj.shape[0], dtype=bool)
    n = adj.shape[0]
    deg = adj.sum(axis=1)
    W = np.where(adj, 1.0 / (1.0 + np.maximum(deg[:, None], deg[None, :])), 0.0)
    W[np.diag_indices(n)] = 1.0 - W.sum(axis=1)
    return W


def graph_adjacency(scenario: Scenario) -> np.ndarray:
    """The scenario's dog graph (``dual.graph``; complete when it is not set), (n, n) bool,
    before the range limit ``dual.comm_radius`` (see ``in_range``)."""
    names = [d.name for d in scenario.dogs]
    n = len(names)
    if scenario.dual.graph is None:
        return complete_graph(n)
    adj = np.zeros((n, n), dtype=bool)
    for a, b in scenario.dual.graph:
        i, j = names.index(a), names.index(b)
        adj[i, j] = adj[j, i] = True
    return adj


def graph_event(pieces: Sequence[Sequence[int]], names: Sequence[str]) -> str:
    """A change of the graph's pieces, in words (a DogStatus event)."""
    if len(pieces) <= 1:
        return "communication graph connected"
    parts = " | ".join("{" + ", ".join(names[k] for k in p) + "}" for p in pieces)
    return f"communication graph in {len(pieces)} pieces: {parts}; each piece shares b in proportion to its dogs"


def in_range(adj: np.ndarray, x_D: np.ndarray, radius: float | None) -> np.ndarray:
    """The edges of ``adj`` between dogs at most ``radius`` m apart (all of them for None)."""
    if radius is None:
        return adj
    d = np.linalg.norm(x_D[:, None, :] - x_D[None, :, :], axis=-1)
    return adj & (d <= radius)


def consensus_weights(adj: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Metropolis weights (n, n) on the graph of the live dogs; dead dogs' rows and columns are
    zero, so the consensus goes on among the others."""
    n = adj.shape[0]
    if alive is None or np.all(alive):
        return metropolis_weights(adj)
    idx = np.flatnonzero(alive)
    W = np.zeros((n, n))
    W[np.ix_(idx, idx)] = metropolis_weights(adj[np.ix_(idx, idx)])
    return W


def is_clique(W: np.ndarray, piece: Sequence[int]) -> bool:
    """Whether every two of the dogs ``piece`` are neighbours on ``W``, and none has another."""
    members = set(piece)
    return all(set(np.flatnonzero(W[d] > 0).tolist()) | {d} == members for d in members)
