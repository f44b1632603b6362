r"""Committed results name no folder of the machine that made them (they must move with the repository)."""

import re
from pathlib import Path

import pytest

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
# an absolute POSIX home/work/temp folder, or a Windows drive, at the start of a token
ABSOLUTE = re.compile(r"""(?:^|[\s"'`(=,])(?:/(?:home|work|tmp|root|Users|mnt|var|opt)/|[A-Za-z]:\\\\)""")


def text_files():
    return sorted(p for p in RESULTS.rglob("*") if p.suffix in {".json", ".md", ".txt"} and p.is_file())


def test_there_are_committed_results_to_check():
    assert len(text_files()) > 10


@pytest.mark.parametrize("path", text_files(), ids=lambda p: str(p.relative_to(RESULTS)))
def test_no_absolute_path_in_committed_results(path):
    hits = [line for line in path.read_text(errors="replace").splitlines() if ABSOLUTE.search(line)]
    assert not hits, f"{path.relative_to(RESULTS)} names absolute paths, e.g. {hits[0][:160]!r}"


def test_the_pattern_finds_absolute_paths_and_spares_relative_ones():
    assert ABSOLUTE.search('"cache": "/work/cache"') and ABSOLUTE.search("--track /home/me/t.csv")
    assert not ABSOLUTE.search("--cache pkpbo-cache --track benchmarks/tracks/polar_course.csv")
    assert not ABSOLUTE.search("regret 3.2/work")
