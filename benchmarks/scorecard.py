r"""The scorecard, writing into this repository's ``benchmarks/results/scorecard``.

A thin wrapper of :func:`pkpbo.study.scorecard.main` (``pkpbo scorecard``); run from the
repository root, e.g. ``python benchmarks/scorecard.py --trials 5 --workers 2``.
"""

from pathlib import Path

from pkpbo.study.scorecard import main

if __name__ == "__main__":
    main(output=Path(__file__).resolve().parent / "results" / "scorecard", prog="python benchmarks/scorecard.py")
