r"""The screening protocol: a candidate's first judgement, on both courses, before the full scorecard.

Three cases per course (the built-in handling course and ``benchmarks/tracks/polar_course.csv``),
chosen for what holds the method back: ``loo-brisk-none`` (close to the demonstrations
but not among them, noise-free: where learning stopped after the first ride),
``loo-smooth-noisy`` (among them, noisy: where the recommendation lagged the rides
asked) and ``misleading-racing-noisy`` (a wrong prior with a noisy passenger); 4 trials
of 30 answers each, every recommendation rule logged in the same runs. It is
``pkpbo scorecard`` twice (so it resumes, and runs that are equal are computed once)::

    python benchmarks/screen.py --methods pk_pbo,pk_pbo_paper,pibo_pbo,standard_pbo,glisp \
        --output benchmarks/results/screening --cache pkpbo-cache --workers 2

About an hour of 2 workers here for five methods with a cold cache (the polar bank,
six searched optima), 25 minutes with the setups cached. A candidate that does not
beat the default there does not get the full scorecard.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pkpbo.study import scorecard

#: The screening cases (each on both courses).
CASES = ("loo-brisk-none", "loo-smooth-noisy", "misleading-racing-noisy")
#: Course name -> ``--track`` (``None``: the built-in course).
COURSES = {"handling": None, "polar": "benchmarks/tracks/polar_course.csv"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", default="pk_pbo,pk_pbo_paper,pibo_pbo,standard_pbo,glisp")
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--output", type=Path, default=Path("benchmarks/results/screening"))
    parser.add_argument("--cache", type=Path, default=Path("pkpbo-cache"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--courses", default=",".join(COURSES), help="comma-separated subset of " + ", ".join(COURSES))
    args = parser.parse_args()
    for course in args.courses.split(","):
        track = COURSES[course]
        scorecard.main(
            [
                "--trials",
                str(args.trials),
                "--iterations",
                str(args.iterations),
                "--workers",
                str(args.workers),
                "--methods",
                args.methods,
                "--cases",
                ",".join(CASES),
                "--output",
                str(args.output / course),
                "--cache",
                str(args.cache),
                *([] if track is None else ["--track", track]),
            ]
        )


if __name__ == "__main__":
    main()
