r"""The command-line options of the studies, without the studies.

``pkpbo scorecard --help`` and ``pkpbo experiment --help`` answer from here, so they
import neither torch nor the planner (stdlib only); :func:`pkpbo.simulation.scorecard.main`
and :func:`pkpbo.simulation.experiment.main` parse with the same parsers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from botorch_pkpbo.methods import DEFAULT_METHOD, METHOD_ALIASES, METHOD_SUMMARIES, METHODS, PUBLIC_METHODS
from pkpbo.defaults import DEFAULT_CACHE, HelpFormatter
from pkpbo.simulation.run_cost import default_estimate_line

#: The scorecard's methods when none are named, in the order its tables report them:
#: the public ones (:data:`~botorch_pkpbo.methods.PUBLIC_METHODS`).
SCORECARD_METHODS = PUBLIC_METHODS
#: What ``--methods`` accepts: the public methods, the candidates measured on the way
#: (so committed results reproduce) and the earlier names.
KNOWN_METHODS = (*SCORECARD_METHODS, *(m for m in METHODS if m not in SCORECARD_METHODS), *METHOD_ALIASES)


def method_lines() -> str:
    r"""One line per public method, then where the others are listed."""
    width = max(map(len, SCORECARD_METHODS))
    lines = [f"  {name:<{width}}  {METHOD_SUMMARIES[name]}" for name in SCORECARD_METHODS]
    candidates = len(KNOWN_METHODS) - len(SCORECARD_METHODS) - len(METHOD_ALIASES)
    lines.append(
        f"  ({candidates} candidates measured before and {len(METHOD_ALIASES)} earlier names "
        "run too: docs/research.rst)"
    )
    return "\n".join(lines)


#: The experiment's studies (``--study``).
STUDIES = ("paper", "misleading", "loo", "ablation")
_SCHEDULER_HELP = (
    "dask.distributed scheduler address, e.g. tcp://10.0.0.5:8786 "
    "(instead of the local pool; docs: Running studies on a cluster)"
)


def scorecard_parser(
    prog: str = "pkpbo scorecard", output: Path = Path("results") / "scorecard"
) -> argparse.ArgumentParser:
    r"""The options of :func:`pkpbo.simulation.scorecard.main`.

    Args:
        prog: The program name shown in the usage line.
        output: The default results folder.

    Returns:
        The parser.
    """
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The scorecard: every leave-one-out passenger and the misleading prior, noise-free and noisy.",
        epilog=f"methods:\n{method_lines()}\n\ntime: with the defaults, "
        + default_estimate_line(SCORECARD_METHODS, 12, 8, 30, 2)
        + f".\n\nexample: {prog} --trials 8 --workers 2",
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--trials",
        type=int,
        default=8,
        help="trials per case and method (seeds 0..trials-1; with distinct passengers, passengers 0..trials-1), "
        "as many as the committed scorecards'; the summary reads these trials only",
    )
    parser.add_argument(
        "--iterations", type=int, default=30, help="answers per trial, as many as the committed scorecards'"
    )
    parser.add_argument("--track", type=str, help="TUMFTM-format centreline CSV (default: built-in course)")
    parser.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    parser.add_argument("--scheduler", help=_SCHEDULER_HELP)
    parser.add_argument(
        "--num-restarts",
        type=int,
        default=8,
        help="optimize_acqf restarts of every PBO method (default 8, the library's)",
    )
    parser.add_argument(
        "--raw-samples",
        type=int,
        default=256,
        help="optimize_acqf raw samples of every PBO method (default 256, the library's)",
    )
    parser.add_argument(
        "--methods",
        default=",".join(SCORECARD_METHODS),
        help="comma-separated methods (default: the public ones below)",
    )
    parser.add_argument("--output", type=Path, default=output, help=f"results folder (default {output})")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"cache folder (default {DEFAULT_CACHE})")
    parser.add_argument("--summarize-only", action="store_true", help="rewrite the summary from the runs there")
    parser.add_argument(
        "--cases", default="", help="comma-separated case names to run, e.g. loo-brisk-none (default: all 12)"
    )
    parser.add_argument("--rerun", default="", help="comma-separated methods whose runs are deleted and run again")
    parser.add_argument(
        "--judge",
        default=None,
        help=f"the method the goals table judges (default: the folder's scorecard's, else {DEFAULT_METHOD})",
    )
    parser.add_argument(
        "--passengers",
        choices=("distinct", "one"),
        default="distinct",
        help="distinct: trial k meets person k of the style (its own parameters, laps and optimum); "
        "one: every trial meets the style itself (default distinct)",
    )
    parser.add_argument("--quick", action="store_true", help="3^5 grid, 10 m steps, fewer restarts (a smoke test)")
    return parser


def experiment_parser(prog: str = "pkpbo experiment", results: Path = Path("results")) -> argparse.ArgumentParser:
    r"""The options of :func:`pkpbo.simulation.experiment.main`.

    Args:
        prog: The program name shown in the usage line.
        results: The default parent of the results folders.

    Returns:
        The parser.
    """
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The paper's simulation study: the default, the paper's method, piBO-PBO, standard PBO and GLISp; "
        "and the paper's other studies.",
        epilog=f"example: {prog} --quick",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--study", choices=STUDIES, default="paper", help="which study")
    parser.add_argument("--quick", action="store_true", help="5 trials, 15 iterations, 10 m steps, 3^5 grid")
    parser.add_argument("--trials", type=int, help="trials per method (default: 5; 5 with --quick)")
    parser.add_argument("--iterations", type=int, help="answers per trial (default: 50; 15 with --quick)")
    parser.add_argument("--track", type=str, help="centreline CSV (x_m,y_m,w_tr_right_m,w_tr_left_m)")
    parser.add_argument("--passenger", type=str, help="passenger style (paper study)")
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes of the bank and of the runs (default: all cores)",
    )
    parser.add_argument("--scheduler", help=_SCHEDULER_HELP)
    parser.add_argument("--output", type=Path, help="results folder of this study")
    parser.add_argument(
        "--results", type=Path, default=results, help=f"parent of the results folders (default {results})"
    )
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help=f"cache folder (default {DEFAULT_CACHE})")
    parser.add_argument("--no-figures", action="store_true", help="write the data only")
    return parser
