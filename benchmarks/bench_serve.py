r"""Tap-to-next-pair latency of ``pkpbo serve``, as a passenger on a tablet sees it.

Starts ``pkpbo serve SESSION`` and drives its passenger page in headless Chromium
(Debian's ``chromium`` via Playwright). A scripted passenger who prefers the calmer ride
(lower typical acceleration; "No preference" within 0.005 g) taps after each pair; the
latency is the time from the tap until the next pair's buttons are enabled (fit,
acquisition and both rides planned). The passenger takes ``--ride-seconds`` before each
tap (the two laps), the time in which the server precomputes the next pair for either
answer; the same session is then served again with ``--no-precompute``, and both are
reported with their ratio (same run); a third run taps as soon as each pair is shown
(before the precomputing can end) and undoes every third answer (``tap_immediately``).
Writes ``benchmarks/results/bench_serve.json``. Timings include whatever else the machine runs:
the load average is recorded.

Run: ``python benchmarks/bench_serve.py SESSION_FILE --answers 10 --ride-seconds 15`` (a copy
of the file is served).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results" / "bench_serve.json"
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def state(port: int) -> dict | None:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=10) as reply:
            return json.loads(reply.read())
    except OSError:
        return None


def drive(
    session: Path, answers: int, ride_seconds: float, precompute: bool, undo_every: int = 0
) -> tuple[float, list[dict]]:
    r"""Serve a copy of ``session`` and answer ``answers`` pairs on its passenger page
    (with ``undo_every`` > 0, every that many answers the passenger also undoes the
    answer, with the page's two taps, and answers again).

    Returns:
        The seconds until the first pair was presented, and one row per answer.
    """
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp())
    served = work / session.name
    shutil.copy(session, served)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    started = time.perf_counter()
    command = [sys.executable, "-m", "pkpbo.cli", "serve", str(served), "--port", str(port)]
    server = subprocess.Popen(
        command + ([] if precompute else ["--no-precompute"]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    rows = []
    try:
        while not (s := state(port)) or not s["pending"]:
            time.sleep(0.05)
        first_pair_s = time.perf_counter() - started
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium") or "/usr/bin/chromium", args=FLAGS)
            page = browser.new_page(viewport={"width": 800, "height": 1100})
            page.goto(f"http://127.0.0.1:{port}/")
            enabled = "() => !document.getElementById('answer-none').disabled"
            page.wait_for_function(enabled, timeout=120_000)
            for _ in range(answers):
                time.sleep(ride_seconds)  # the passenger rides both laps before answering
                pair = state(port)["pending"]
                count = state(port)["answers"]
                calm = {k: pair[k].get("typical_g", 1e9) for k in ("a", "b")}
                winner = "none" if abs(calm["a"] - calm["b"]) < 0.005 else min(calm, key=calm.get)
                tap = time.perf_counter()
                page.click(f"#answer-{winner}")
                page.wait_for_selector("text=Saved:", timeout=120_000)
                saved = time.perf_counter() - tap
                page.wait_for_function(
                    f"() => document.getElementById('answers').textContent.startsWith('{count + 1} answer')",
                    timeout=120_000,
                )
                page.wait_for_function(enabled, timeout=120_000)
                row = {
                    "answers_before": count,
                    "winner": winner,
                    "tap_to_saved_s": saved,
                    "tap_to_next_pair_s": time.perf_counter() - tap,
                }
                if undo_every and (count + 1) % undo_every == 0:
                    page.click("#undo")
                    tap = time.perf_counter()
                    page.click("#undo")  # the second tap withdraws
                    page.wait_for_selector("text=Last answer undone", timeout=120_000)
                    row["tap_to_undone_s"] = time.perf_counter() - tap
                    page.wait_for_function(enabled, timeout=120_000)
                    page.click(f"#answer-{winner}")
                    page.wait_for_function(
                        f"() => document.getElementById('answers').textContent.startsWith('{count + 1} answer')",
                        timeout=120_000,
                    )
                    page.wait_for_function(enabled, timeout=120_000)
                rows.append(row)
            browser.close()
    finally:
        server.kill()
        server.wait()
        shutil.rmtree(work, ignore_errors=True)
    return first_pair_s, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("session", type=Path)
    parser.add_argument("--answers", type=int, default=10)
    parser.add_argument(
        "--ride-seconds",
        type=float,
        default=15.0,
        help="time the passenger takes before each tap (two laps take minutes; default 15)",
    )
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    result = {"session": args.session.name, "answers": args.answers, "ride_seconds": args.ride_seconds}
    # "tap_immediately": the passenger taps as soon as a pair is shown, before its
    # precomputing can have ended, and undoes every third answer
    modes = (
        ("precompute", True, args.ride_seconds, 0),
        ("no_precompute", False, args.ride_seconds, 0),
        ("tap_immediately", True, 0.0, 3),
    )
    for mode, precompute, ride_seconds, undo_every in modes:
        first_pair_s, rows = drive(args.session, args.answers, ride_seconds, precompute, undo_every)
        latencies = [r["tap_to_next_pair_s"] for r in rows]
        decided = [r["tap_to_next_pair_s"] for r in rows if r["winner"] != "none"]
        undone = [r["tap_to_undone_s"] for r in rows if "tap_to_undone_s" in r]
        result[mode] = {
            "first_pair_after_start_s": first_pair_s,
            "tap_to_saved_median_s": statistics.median(r["tap_to_saved_s"] for r in rows),
            "tap_to_saved_max_s": max(r["tap_to_saved_s"] for r in rows),
            "tap_to_undone_median_s": statistics.median(undone) if undone else None,
            "tap_to_next_pair_median_s": statistics.median(latencies),
            "tap_to_next_pair_max_s": max(latencies),
            "tap_to_next_pair_median_s_a_or_b": statistics.median(decided) if decided else None,
            "per_answer": rows,
        }
    result["precompute_over_no_precompute"] = (
        result["precompute"]["tap_to_next_pair_median_s"] / result["no_precompute"]["tap_to_next_pair_median_s"]
    )
    result.update({"load_average_1min_at_end": os.getloadavg()[0], "cpus": os.cpu_count()})
    print(
        json.dumps(
            {
                k: ({kk: vv for kk, vv in v.items() if kk != "per_answer"} if isinstance(v, dict) else v)
                for k, v in result.items()
            },
            indent=2,
        )
    )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
