r"""Compute slots shared by the sessions of one server, the pending pairs first.

A study server owns many sessions; each plans its passenger's next pair and, while the
passenger rides, precomputes the pairs after each possible answer. On a machine of few
cores, all of them at once only share the cores and starve the threads that take the
answers, and a passenger waiting for their next pair would queue behind other
passengers' guesses. :class:`ComputeSlots` lets at most ``slots`` of that work run at
once and gives a free slot to urgent work (a pair a passenger waits for) before
speculative work (a precomputed pair).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager


class ComputeSlots:
    r"""At most ``slots`` holders at once; urgent requests before speculative ones, each
    kind in the order it asked (no passenger's pair waits behind later ones).

    Args:
        slots: How many may compute at once (``>= 1``).
    """

    def __init__(self, slots: int) -> None:
        if slots < 1:
            raise ValueError(f"compute slots must be at least 1, got {slots}.")
        self.slots = slots
        self._free = slots
        self._waiting: dict[bool, deque[object]] = {True: deque(), False: deque()}
        self._changed = threading.Condition()

    def _my_turn(self, ticket: object, urgent: bool) -> bool:
        if self._free == 0 or self._waiting[urgent][0] is not ticket:
            return False
        return urgent or not self._waiting[True]

    @contextmanager
    def slot(self, urgent: bool = True) -> Iterator[None]:
        r"""Hold a slot for the ``with`` block; speculative work waits while urgent work does.

        Args:
            urgent: Whether someone waits for the result (the pending pair) or it is a
                guess (a pair precomputed for an answer not given yet).
        """
        ticket = object()
        with self._changed:
            self._waiting[urgent].append(ticket)
            try:
                self._changed.wait_for(lambda: self._my_turn(ticket, urgent))
            finally:
                self._waiting[urgent].remove(ticket)
            self._free -= 1
            self._changed.notify_all()  # the next in line may take another free slot
        try:
            yield
        finally:
            with self._changed:
                self._free += 1
                self._changed.notify_all()
