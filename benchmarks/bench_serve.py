r"""Tap-to-next-pair latency of ``pkpbo serve``, as a passenger on a tablet sees it.

Starts ``pkpbo serve SESSION`` and drives its passenger page in headless Chromium
(Debian's ``chromium`` via Playwright). A scripted passenger who prefers the calmer ride
(lower typical acceleration; "No preference" within 0.005 g) taps after each pair; the
latency is the time from the tap until the next pair's buttons are enabled (fit,
acquisition and both rides planned). Reports medians per answer count; writes
``benchmarks/results/bench_serve.json``. Timings include whatever else the machine runs:
the load average is recorded.

Run: ``python benchmarks/bench_serve.py SESSION_FILE --answers 10`` (a copy of the file is served).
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
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]


def state(port: int) -> dict | None:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=10) as reply:
            return json.loads(reply.read())
    except OSError:
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("session", type=Path)
    parser.add_argument("--answers", type=int, default=10)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp())
    served = work / args.session.name
    shutil.copy(args.session, served)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    started = time.perf_counter()
    server = subprocess.Popen([sys.executable, "-m", "pkpbo.cli", "serve", str(served), "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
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
            for _ in range(args.answers):
                pair = state(port)["pending"]
                answers = state(port)["answers"]
                calm = {k: pair[k].get("typical_g", 1e9) for k in ("a", "b")}
                winner = "none" if abs(calm["a"] - calm["b"]) < 0.005 else min(calm, key=calm.get)
                tap = time.perf_counter()
                page.click(f"#answer-{winner}")
                page.wait_for_function(f"() => document.body.innerText.includes('{answers + 1} answer(s) so far')",
                                       timeout=120_000)
                page.wait_for_function(enabled, timeout=120_000)
                rows.append({"answers_before": answers, "winner": winner, "tap_to_next_pair_s": time.perf_counter() - tap})
            browser.close()
    finally:
        server.kill()
        server.wait()
        shutil.rmtree(work, ignore_errors=True)
    latencies = [r["tap_to_next_pair_s"] for r in rows]
    result = {"session": str(args.session), "answers": args.answers, "first_pair_after_start_s": first_pair_s,
              "tap_to_next_pair_median_s": statistics.median(latencies), "tap_to_next_pair_max_s": max(latencies),
              "per_answer": rows, "load_average_1min_at_end": os.getloadavg()[0], "cpus": os.cpu_count()}
    print(json.dumps({k: v for k, v in result.items() if k != "per_answer"}, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
