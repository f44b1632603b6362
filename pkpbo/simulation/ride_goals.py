r"""The goals of "the ride a passenger keeps", decided from one ``scorecard.json`` case.

Medians over trials; the best baseline is the best of ``standard_pbo``, ``glisp`` and
``pibo_pbo`` at that budget; a method's recommendation is its own rule's:

* recommendation: interior passengers (``smooth``, ``brisk``, ``sporty``) at most 1.0x
  the best baseline's after 5, 10, 20 answers; the others at most 1.25x after 10, 20, 30;
* never far from what was asked: at most 1.2x the method's own simple regret after 10,
  20, 30 answers noise-free, 1.5x noisy;
* simple regret: interior at most 1.0x the best baseline after 1, 5, 10, 20 answers and
  1.1x after 30; the others 1.25x after 10, 20, 30;
* a wrong prior costs little: the misleading prior, noisy, recommends at most 1.5x
  standard PBO's after 10 answers and 1.25x after 20 and 30;
* better than the paper: recommendation at most ``pk_pbo_paper``'s after 5, 10, 20, 30;
* headline: interior, the recommendation after 10 answers at most standard PBO's after 30;
* no stall: behind the best baseline after 20 answers => simple regret at 20 below that at 5.

A goal is decided only where the runs give both of its numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pkpbo.simulation import scorecard_summary

#: The baselines whose best, per budget, the goals compare against.
BASELINES = ("standard_pbo", "glisp", "pibo_pbo")
#: The passengers whose goals are the interior ones.
INTERIOR = ("smooth", "brisk", "sporty")
SIMPLE, RECOMMENDED = "simple_regret_median", "recommendation_regret_median"
#: Medians may exceed a limit by this much (their rounding).
_SLACK = 1e-9
#: ``(curve, answers) -> (who, median)`` of what a goal holds a method against.
Reference = Callable[[str, int], "tuple[str, float] | None"]


@dataclass(frozen=True)
class RideGoal:
    r"""One decided goal: met if ``value <= limit * reference``.

    Attributes:
        name: The goal, with its limit and budget (``"rec <= 1.25x best baseline @10"``).
        value: The judged method's median.
        reference: What it is held against (for ``"no stall @20"``: 1 if stalled, against 0).
        limit: The allowed ratio.
        against: Who gives the reference (a baseline's name, ``"own simple"``, ...).
        detail: The numbers to print where ``value`` and ``reference`` are not a ratio.
    """

    name: str
    value: float
    reference: float
    limit: float
    against: str
    detail: str = ""

    @property
    def met(self) -> bool:
        r"""Whether the method meets the goal."""
        return self.value <= self.limit * self.reference + _SLACK

    def numbers(self) -> str:
        r"""The goal's numbers as the summary prints them."""
        if self.detail:
            return self.detail
        ratio = self.value / self.reference if self.reference > 0 else float("inf") if self.value > 0 else 1.0
        return f"{self.value:.4g} vs {self.reference:.4g} ({self.against}, {ratio:.2f}x)"


def median(case: dict, method: str, key: str, i: int) -> float | None:
    r"""The median ``key`` of ``method`` after ``i`` answers (``None`` if not run)."""
    curve = case["methods"].get(method, {}).get(key) or []
    return curve[i] if i < len(curve) else None


def best_baseline(case: dict, key: str, i: int) -> tuple[str, float] | None:
    r"""``(name, value)`` of the baseline with the lowest median ``key`` after ``i`` answers."""
    return scorecard_summary.best_baseline(case["methods"], key, i, BASELINES)


def is_interior(case: dict) -> bool:
    r"""Whether the case's goals are the interior ones (a held-out interior passenger)."""
    return case["study"] == "loo" and case["passenger"] in INTERIOR


def ride_goals(case: dict, method: str) -> list[RideGoal]:
    r"""Every goal of "the ride a passenger keeps" that the case's runs decide for ``method``.

    Args:
        case: A ``scorecard.json`` case entry (``study``, ``passenger``, ``noise``,
            ``methods`` with median curves).
        method: The judged method.

    Returns:
        The decided goals, in the order of the module's list.
    """
    interior, noisy = is_interior(case), case["noise"] != "none"

    def of(other: str, label: str) -> Reference:
        return lambda key, i: None if (v := median(case, other, key, i)) is None else (label, v)

    def best(key: str, i: int) -> tuple[str, float] | None:
        return best_baseline(case, key, i)

    near = 1.5 if noisy else 1.2
    rec = [(5, 1.0), (10, 1.0), (20, 1.0)] if interior else [(10, 1.25), (20, 1.25), (30, 1.25)]
    simple = [(1, 1.0), (5, 1.0), (10, 1.0), (20, 1.0), (30, 1.1)] if interior else [(10, 1.25), (20, 1.25), (30, 1.25)]
    # (label, (budget, limit) pairs, the method's curve, the reference, the reference's curve)
    specs: list[tuple[str, list[tuple[int, float]], str, Reference, str]] = [
        ("rec <= {}x best baseline", rec, RECOMMENDED, best, RECOMMENDED),
        ("rec <= {}x own simple", [(i, near) for i in (10, 20, 30)], RECOMMENDED, of(method, "own simple"), SIMPLE),
        ("simple <= {}x best baseline", simple, SIMPLE, best, SIMPLE),
    ]
    if case["study"] == "misleading" and noisy:
        wrong = [(10, 1.5), (20, 1.25), (30, 1.25)]
        specs.append(("rec <= {}x standard PBO", wrong, RECOMMENDED, of("standard_pbo", "standard_pbo"), RECOMMENDED))
    if method != "pk_pbo_paper":
        paper = [(i, 1.0) for i in (5, 10, 20, 30)]
        specs.append(("rec <= {}x paper", paper, RECOMMENDED, of("pk_pbo_paper", "pk_pbo_paper"), RECOMMENDED))
    out = []
    for label, limits, key, reference, reference_key in specs:
        for i, limit in limits:
            mine, theirs = median(case, method, key, i), reference(reference_key, i)
            if mine is not None and theirs is not None:
                out.append(RideGoal(f"{label.format(limit)} @{i}", mine, theirs[1], limit, theirs[0]))
    rec10, standard30 = median(case, method, RECOMMENDED, 10), median(case, "standard_pbo", RECOMMENDED, 30)
    if interior and rec10 is not None and standard30 is not None:
        out.append(RideGoal("headline: rec @10 <= standard PBO rec @30", rec10, standard30, 1.0, "standard_pbo @30"))
    stall = _no_stall(case, method)
    return out + ([stall] if stall is not None else [])


def _no_stall(case: dict, method: str) -> RideGoal | None:
    s5, s20 = median(case, method, SIMPLE, 5), median(case, method, SIMPLE, 20)
    b20 = best_baseline(case, SIMPLE, 20)
    if s5 is None or s20 is None or b20 is None:
        return None
    stalled = s20 > b20[1] and not s20 < s5
    detail = f"@5 {s5:.4g}, @20 {s20:.4g}, best baseline @20 {b20[1]:.4g} ({b20[0]})"
    return RideGoal("no stall @20", 1.0 if stalled else 0.0, 0.0, 1.0, b20[0], detail)
