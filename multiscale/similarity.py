"""Which Gauss points share one DEM run (material.similarity; multiscale.adaptive.Similarity):
a grid in the space of each point's strain, stress and strain-rate history, numpy only and O(n log n).

A point's features are its accumulated strain (Mandel), its stress in strain units (a stress of
its own |p0| counts as STRESS_SCALE of strain: dense sand under p0 gains about p0 of deviatoric
stress over 1 % of axial strain before its peak) and its last step's strain increment, counted
INCREMENT_SCALE times: two points whose states agree but which are strained at different rates
would part by the tolerance within a few steps, and a copied packing would then start from a
state its point never had. Points of one origin (the packing file they started from) whose features
fall in one grid cell of COARSEN x the tolerance form a group, and its lowest-index point answers
for it. A grid is no similarity matrix: it never compares pairs (no n^2 time or memory), and two
points astride a cell boundary stay apart however close.
"""
import numpy as np

from multiscale.tensors import largest_component, mean_and_deviatoric

STRESS_SCALE = 0.01  # strain per |p0| of stress
COARSEN = 0.5  # the grid cell, a fraction of the tolerance: a point joins a group only well within it
# the last increment's weight: points in one cell strain at rates within COARSEN / INCREMENT_SCALE
# of the tolerance a step of each other, and take ten steps or more to part by the tolerance
INCREMENT_SCALE = 5.0


def features(strain, stress, p0, increment):
    """(n, 3m) features of n points: accumulated strain, stress in strain units and the last
    step's strain increment, weighted."""
    return np.hstack([strain, stress * (STRESS_SCALE / np.abs(p0))[:, None], INCREMENT_SCALE * increment])


def initial_pressure(stress):
    """|p| of each point's initial stress (the stress scale of its features)."""
    return np.abs(mean_and_deviatoric(stress)[0])


def groups(feats, origin, cell, eligible):
    """The representative of every eligible point: the lowest-index eligible point of the same
    origin whose features lie in the same grid cell of size ``cell``; -1 where not eligible."""
    n = len(origin)
    rep = np.full(n, -1, dtype=np.int64)
    idx = np.flatnonzero(eligible)
    if not idx.size:
        return rep
    keys = np.column_stack([np.asarray(origin)[idx], np.floor(feats[idx] / cell).astype(np.int64)])
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    first = np.full(inverse.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, inverse, idx)
    rep[idx] = first[inverse]
    return rep


def distance(strain, i, j):
    """The strain distance (largest Mandel component) between points i and j."""
    return largest_component(strain[i] - strain[j])
