r"""Compare two folders of run CSVs ride by ride: are the rides, the answers and the
utilities the same?

The check of a refactoring that must not change behaviour: run one scorecard case for
every method before and after it (fresh ``--output`` folders, one cache), then

    python benchmarks/compare_runs.py BEFORE/runs/loo-smooth-none AFTER/runs/loo-smooth-none \
        --out benchmarks/results/house_check.json --labels "commit A" "commit B"

Per run file: whether every ride (``theta_0..4``), iteration, kind, side and answer is
identical, and the largest relative difference of the utilities.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from pkpbo.study.scorecard_folder import run_files

THETAS = [f"theta_{i}" for i in range(5)]
RIDE_COLUMNS = ["iteration", "evaluation", "kind", "side", "won", *THETAS]


def compare(before: Path, after: Path, kinds: tuple[str, ...] = ("query", "recommendation")) -> list[dict]:
    r"""One record per run file of ``before`` (a file missing in ``after`` is reported),
    on the rows of ``kinds`` (rows a newer version logs besides, such as the
    recommendation rules' ``recommendation:<rule>``, are left out)."""
    records = []
    for path in run_files(before):
        other = after / path.name
        if not other.exists():
            records.append({"run": path.name, "missing_after": True})
            continue
        x, y = (frame[frame.kind.isin(kinds)].reset_index(drop=True) for frame in map(pd.read_csv, (path, other)))
        same_shape = x.shape == y.shape
        records.append(
            {
                "run": path.name,
                "rows": len(x),
                "rides_and_answers_identical": bool(same_shape and x[RIDE_COLUMNS].equals(y[RIDE_COLUMNS])),
                "utilities_bitwise_identical": bool(same_shape and (x.utility == y.utility).all()),
                "utility_max_relative_difference": (
                    float(np.max(np.abs(x.utility - y.utility) / np.abs(y.utility))) if same_shape else None
                ),
            }
        )
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--out", type=Path, help="write the records as JSON here")
    parser.add_argument("--labels", nargs=2, default=("before", "after"), help="what made each folder's runs")
    args = parser.parse_args()
    records = compare(args.before, args.after)
    print(pd.DataFrame(records).to_string(index=False))
    if args.out:
        args.out.write_text(
            json.dumps({"before": args.labels[0], "after": args.labels[1], "runs": records}, indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
