r"""BoTorch's own preference tests, run on BoTorch's ``PairwiseGP`` and with
``PriorInformedPairwiseGP`` swapped in, on the installed BoTorch.

BoTorch's wheels carry no tests, so the test files come from a BoTorch git checkout
(``--botorch-repo``, e.g. the snapshot ``fetch github:pytorch/botorch`` gives; read with
``git show REV:PATH``, nothing is copied into this repository). Each file runs twice in a
temporary folder: once as it is, once with a ``conftest.py`` that binds
``botorch.models.PairwiseGP`` (and ``botorch.models.pairwise_gp.PairwiseGP``) to our
model before the tests import it. A test that fails for BoTorch's own class too is a
gap between the test files and the installed BoTorch, not ours; the JSON names each.

Writes ``benchmarks/results/botorch_suite.json``.

Run: ``python benchmarks/botorch_suite.py --botorch-repo PATH/TO/botorch``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import botorch

RESULTS = Path(__file__).resolve().parent / "results" / "botorch_suite.json"
TEST_FILES = (
    "test/models/test_pairwise_gp.py",
    "test/models/likelihoods/test_pairwise_likelihood.py",
    "test/acquisition/test_preference.py",
    "test/sampling/test_pairwise_sampler.py",
)
SWAP = """import botorch.models as models
import botorch.models.pairwise_gp as pairwise_gp
from botorch_pkpbo.models import PriorInformedPairwiseGP

models.PairwiseGP = pairwise_gp.PairwiseGP = PriorInformedPairwiseGP
"""
OUTCOME = re.compile(r"^(PASSED|FAILED|ERROR|SUBPASSED|SUBFAILED)(?:\[([^\]]*)\])? (\S+)(?: - (.*))?")


def outcomes(folder: Path) -> list[dict[str, str]]:
    r"""Every test's and subtest's outcome from ``pytest -rA`` in ``folder``."""
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", "."],
        cwd=folder,
        capture_output=True,
        text=True,
        timeout=1800,
        env={**os.environ, "COLUMNS": "400"},
    )  # the summary's reasons untruncated
    found = []
    for line in run.stdout.splitlines():
        match = OUTCOME.match(line)
        if match:
            kind, subtest, test, reason = match.groups()
            found.append({"test": test, "subtest": subtest or "", "outcome": kind, "reason": reason or ""})
    if not found:
        raise RuntimeError(f"pytest reported no outcomes:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")
    return found


def counts(found: list[dict[str, str]]) -> dict[str, int]:
    r"""Tests run, and tests passed in full (no failed subtest: pytest prints a test whose
    subtests failed as PASSED too)."""
    tests = {f["test"] for f in found if not f["outcome"].startswith("SUB")}
    failing = {f["test"] for f in found if "FAILED" in f["outcome"] or f["outcome"] == "ERROR"}
    return {
        "tests": len(tests),
        "tests_passed_in_full": len(tests - failing),
        "subtests_failed": sum(f["outcome"] == "SUBFAILED" for f in found),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--botorch-repo", type=Path, required=True, help="a BoTorch git checkout or bare repository")
    parser.add_argument("--rev", default="HEAD", help="the revision whose test files are run (default HEAD)")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    commit = subprocess.run(
        ["git", "-C", str(args.botorch_repo), "rev-parse", args.rev], check=True, capture_output=True, text=True
    ).stdout.strip()
    result = {"installed_botorch": botorch.__version__, "test_files_commit": commit, "test_files": list(TEST_FILES)}
    with tempfile.TemporaryDirectory() as tmp:
        for name, conftest in (("botorch_pairwise_gp", ""), ("prior_informed_pairwise_gp", SWAP)):
            folder = Path(tmp) / name
            folder.mkdir()
            for path in TEST_FILES:
                text = subprocess.run(
                    ["git", "-C", str(args.botorch_repo), "show", f"{commit}:{path}"],
                    check=True,
                    capture_output=True,
                    text=True,
                ).stdout
                (folder / Path(path).name).write_text(text)
            (folder / "conftest.py").write_text(conftest)
            found = outcomes(folder)
            result[name] = {
                **counts(found),
                "failed": [f for f in found if "FAILED" in f["outcome"] or f["outcome"] == "ERROR"],
            }
    failed_for_botorch = {(f["test"], f["subtest"]) for f in result["botorch_pairwise_gp"]["failed"]}
    result["failed_for_ours_only"] = [
        f for f in result["prior_informed_pairwise_gp"]["failed"] if (f["test"], f["subtest"]) not in failed_for_botorch
    ]
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "test_files"}, indent=2))


if __name__ == "__main__":
    main()
