"""Synthetic preference problems shared by the model tests."""

import torch


def random_problem(n: int = 12, d: int = 3, m: int = 20, seed: int = 0, noise: float = 0.0):
    """Datapoints in [0, 1]^d, and m distinct-pair comparisons of a smooth utility."""
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, d, generator=g, dtype=torch.float64)
    utility = torch.sin(3 * X).sum(-1) + noise * torch.randn(n, generator=g, dtype=torch.float64)
    pairs = []
    while len(pairs) < m:
        i, j = torch.randint(0, n, (2,), generator=g).tolist()
        if i != j:
            pairs.append([i, j] if utility[i] > utility[j] else [j, i])
    return X, torch.tensor(pairs), utility
