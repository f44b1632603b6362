import numpy as np

from botorch_pkpbo.prior_data import PriorData, grid, select_pairs

BOUNDS = np.array([[0.0, 0.0], [1.0, 1.0]])


def utility(theta):
    return -float(((np.asarray(theta) - 0.3) ** 2).sum())


def write_prior(path):
    r"""A virtual DM's 9 comparisons on a 4 x 4 grid, its optimum 0.05 off the passenger's."""
    points = grid(BOUNDS, 4)
    u = np.array([utility(p + 0.05) for p in points])
    PriorData.from_pairs(points, u, select_pairs(u, 9)).save(path)
    return path
