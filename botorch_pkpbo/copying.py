r"""Copies and pickles of modules whose attributes hold autograd graphs.

A fitted :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` keeps tensors that carry
the gradient of its hyperparameters (the MAP utilities, the likelihood's prior-mean
offset), so that the Laplace evidence can be differentiated. PyTorch refuses to
deepcopy or pickle such non-leaf tensors; BoTorch's ``PairwiseGP`` drops them from its
copies. Here a copy keeps their values, detached: its posterior is the original's, and
the next fit rebuilds the graph.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from torch import Tensor
from torch.nn import Module


def _is_graph(value: object) -> bool:
    return isinstance(value, Tensor) and value.grad_fn is not None


@contextmanager
def graph_free(module: Module) -> Iterator[None]:
    r"""Within the block, every non-leaf tensor attribute of ``module`` and its submodules
    is its detached value; the originals are restored afterwards.

    Args:
        module: A module.
    """
    swapped: list[tuple[dict[str, Any], str, Tensor]] = []
    try:
        for part in module.modules():
            for holder in (vars(part), part._buffers):  # BoTorch keeps the MAP utilities as buffers
                for name, value in list(holder.items()):
                    if _is_graph(value):
                        swapped.append((holder, name, value))
                        holder[name] = value.detach()
        yield
    finally:
        for holder, name, value in swapped:
            holder[name] = value


class GraphFreeCopy:
    r"""Mixin of a module: ``copy.deepcopy`` and ``pickle`` keep its non-leaf tensor
    attributes as their detached values (place it before ``PairwiseGP`` in the bases)."""

    def __deepcopy__(self, memo: dict[int, Any]) -> Any:
        new = self.__class__.__new__(self.__class__)
        memo[id(self)] = new
        with graph_free(self):  # type: ignore[arg-type]
            new.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return new

    def __getstate__(self) -> dict[str, Any]:
        state = {name: _detached(value) for name, value in self.__dict__.items()}
        if "_buffers" in state:
            state["_buffers"] = type(state["_buffers"])((k, _detached(v)) for k, v in state["_buffers"].items())
        return state


def _detached(value: Any) -> Any:
    return value.detach() if _is_graph(value) else value
