import threading
import time

import pytest

from pkpbo.web.compute_slots import ComputeSlots


def test_no_more_than_the_slots_compute_at_once():
    slots, lock, running, most = ComputeSlots(2), threading.Lock(), [0], [0]

    def work():
        with slots.slot(urgent=False):
            with lock:
                running[0] += 1
                most[0] = max(most[0], running[0])
            time.sleep(0.02)
            with lock:
                running[0] -= 1

    threads = [threading.Thread(target=work) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert most[0] == 2 and running[0] == 0


def order_served(waiters: list[tuple[str, bool]]) -> list[str]:
    r"""The order in which ``(name, urgent)`` waiters, queued one after another behind a
    holder of the only slot, get it once the holder lets go."""
    slots, order = ComputeSlots(1), []
    held, release = threading.Event(), threading.Event()

    def holder():
        with slots.slot():
            held.set()
            release.wait()

    def waiter(name, urgent):
        with slots.slot(urgent=urgent):
            order.append(name)

    threads = [threading.Thread(target=holder)]
    threads[0].start()
    held.wait()
    for name, urgent in waiters:
        threads.append(threading.Thread(target=waiter, args=(name, urgent)))
        threads[-1].start()
        time.sleep(0.03)  # each queues after the one before
    release.set()
    for thread in threads:
        thread.join(timeout=10)
    return order


def test_a_waiting_pending_pair_goes_before_a_guess_queued_earlier():
    assert order_served([("guess", False), ("pending", True)]) == ["pending", "guess"]


def test_pending_pairs_take_their_turns_in_the_order_they_asked():
    names = ["P001", "P002", "P003", "P004"]
    assert order_served([(name, True) for name in names]) == names


def test_a_slot_is_freed_when_the_work_fails():
    slots = ComputeSlots(1)
    with pytest.raises(RuntimeError):
        with slots.slot():
            raise RuntimeError("planning failed")
    with slots.slot(urgent=False):  # would wait forever had the slot been kept
        pass


def test_at_least_one_slot():
    with pytest.raises(ValueError, match="at least 1"):
        ComputeSlots(0)
