r"""The pages in headless Chromium (Debian's ``chromium``, driven by Playwright), as a
passenger and an engineer use them, against a real ``pkpbo serve``.

Skipped where ``/usr/bin/chromium`` is missing, unless ``PKPBO_REQUIRE_BROWSER=1`` (set
by ``.ci/run``, which installs it). ``PKPBO_SCREENSHOT_DIR`` also saves the screenshots
there (the docs' are made so).
"""

import functools
import http.server as http_server
import json
import os
import shutil
import threading
import urllib.request
from pathlib import Path

import pytest

from tests.pkpbo.web.conftest import make_session, wait_for
from tests.pkpbo.web.test_app import _try, free_port, http, rows, start_server

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    if os.environ.get("PKPBO_REQUIRE_BROWSER") == "1":
        raise RuntimeError(f"browser tests required but {CHROMIUM} is missing (apt-get install chromium)")
    pytest.skip("Debian's chromium is not installed", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api")

FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield browser
        browser.close()


def serving(session_file, *flags):
    port = free_port()
    process = start_server(session_file, port, *flags)
    wait_for(lambda: _try(lambda: http(port, "/api/state")["pending"]))
    yield port, session_file
    process.kill()
    process.wait()


@pytest.fixture
def server(session_file):
    yield from serving(session_file)


@pytest.fixture
def planning_server(tmp_path):
    r"""A server that plans the next pair only after the answer, so that planning can be seen.

    Its rides are planned at 2 m steps (1196 nodes), so that planning after an answer
    lasts seconds, not the fraction of a second a reload takes: at 10 m, with the
    planner's compiled derivatives, the next pair was ready before the reloaded page
    asked for it."""
    path = tmp_path / "alice.pkpbo"
    make_session(path, step_m=2.0)
    yield from serving(path, "--no-precompute")


def tablet(browser):
    return browser.new_page(viewport={"width": 800, "height": 1100})


def shown_lap_time(page, ride):
    return page.locator(f"#ride-{ride} ul").inner_text()


def screenshot(page, tmp_path, name):
    path = tmp_path / name
    page.screenshot(path=str(path), full_page=True)
    assert path.stat().st_size > 10_000
    if os.environ.get("PKPBO_SCREENSHOT_DIR"):
        shutil.copy(path, Path(os.environ["PKPBO_SCREENSHOT_DIR"]) / name)


def test_tap_b_records_it_and_the_next_pair_appears(browser, server, tmp_path):
    port, path = server
    page = tablet(browser)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_selector("#ride-a ul li")
    first = http(port, "/api/state")["pending"]
    assert "lap" in shown_lap_time(page, "a") and f"{first['b']['lap_time_s']:.1f} s" in shown_lap_time(page, "b")
    screenshot(page, tmp_path, "serve_passenger.png")
    page.click("#answer-b")
    page.wait_for_selector("text=Saved: Ride B")
    assert rows(path)[0] == (first["pair_id"], "b", 0)
    page.wait_for_selector("text=1 answer so far")
    wait_for(lambda: (s := http(port, "/api/state"))["pending"] and s["pending"]["pair_id"] != first["pair_id"])
    page.wait_for_function("() => !document.getElementById('answer-a').disabled")
    second = http(port, "/api/state")["pending"]
    assert f"{second['a']['lap_time_s']:.1f} s" in shown_lap_time(page, "a")


def test_two_fast_taps_record_one_answer_and_a_second_device_gets_told(browser, server):
    port, path = server
    page, other = tablet(browser), tablet(browser)
    for p in (page, other):
        p.goto(f"http://127.0.0.1:{port}/")
        p.wait_for_function("() => !document.getElementById('answer-a').disabled")
    shown = http(port, "/api/state")["pending"]["pair_id"]
    page.evaluate("() => { const b = document.getElementById('answer-a'); b.click(); b.click(); }")
    page.wait_for_selector("text=Saved: Ride A")
    # the other page answers the pair it showed; its next poll may already show the next pair
    # (precomputed, ready within milliseconds), so it answers through its own post() with the old id
    other.evaluate("(id) => post('/api/answer', {pair_id: id, winner: 'b'}, 'Saving ...', () => 'Saved')", shown)
    other.wait_for_selector("text=already answered")
    assert [r[1] for r in rows(path) if r[1] is not None] == ["a"]


def test_reload_mid_planning_shows_the_same_pending_pair(browser, planning_server, tmp_path):
    port, path = planning_server
    page = tablet(browser)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_function("() => !document.getElementById('answer-a').disabled")
    page.click("#answer-a")
    page.reload()
    page.wait_for_selector("text=Planning the next pair", timeout=10_000)
    page.wait_for_function("() => !document.getElementById('answer-b').disabled")
    shown = http(port, "/api/state")["pending"]
    page.reload()
    page.wait_for_function("() => !document.getElementById('answer-b').disabled")
    assert f"{shown['a']['lap_time_s']:.1f} s" in shown_lap_time(page, "a")
    assert http(port, "/api/state")["pending"]["pair_id"] == shown["pair_id"]
    assert [r for r in rows(path) if r[1] is None] == [(shown["pair_id"], None, 0)]
    engineer = browser.new_page(viewport={"width": 1440, "height": 1100})
    engineer.goto(f"http://127.0.0.1:{port}/engineer")
    for plot in ("pair-speed", "pair-gg", "best-speed"):
        engineer.wait_for_function(f"() => document.getElementById('{plot}').naturalWidth > 0", timeout=60_000)
    engineer.wait_for_selector("#history td")
    engineer.wait_for_selector("text=theta a_x_pos")  # theta with the weights' names
    engineer.wait_for_selector("text=Best theta after")
    engineer.wait_for_function("() => plotsKey && plotsKey.split('|')[1] !== '-'")  # the best's plot requested
    engineer.wait_for_function("() => document.getElementById('best-speed').complete")
    widths = engineer.evaluate(
        "() => [...document.querySelectorAll('.scroll, .plots')].map(e => e.getBoundingClientRect().right)"
    )
    assert max(widths) <= 1440  # tables scroll inside their own box
    assert engineer.evaluate("() => document.documentElement.scrollWidth") <= 1440
    engineer.click("button[data-ride='a']")
    engineer.wait_for_selector("button[data-ride='a'][aria-pressed='true']")  # the ride being driven is shown
    screenshot(engineer, tmp_path, "serve_engineer.png")
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/plots/pair-speed.svg", timeout=60) as reply:
        svg = reply.read().decode()
    assert "speed [km/h]" in svg and "distance along the lap s [m]" in svg and "ride A" in svg
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/plots/pair-gg.svg", timeout=60) as reply:
        assert "0.1 g" in reply.read().decode()


def test_a_page_of_another_site_cannot_answer(browser, server, tmp_path):
    port, path = server
    shown = http(port, "/api/state")["pending"]["pair_id"]
    target = f"http://127.0.0.1:{port}/api/answer"
    body = f'{{"pair_id": {shown}, "winner": "a", "pad": "'
    (tmp_path / "evil.html").write_text(f"""<!doctype html><html><body>
<form id="f" method="POST" action="{target}" enctype="text/plain">
<input name='{body}' value='"}}'></form>
<script>
fetch("{target}", {{method: "POST", mode: "no-cors", headers: {{"Content-Type": "text/plain"}},
                    body: JSON.stringify({{pair_id: {shown}, winner: "b"}})}}).finally(() => f.submit());
</script></body></html>""")
    handler = functools.partial(http_server.SimpleHTTPRequestHandler, directory=str(tmp_path))
    evil = http_server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        page = tablet(browser)  # "localhost" is another site than 127.0.0.1
        with page.expect_navigation(url=target):
            page.goto(f"http://localhost:{evil.server_address[1]}/evil.html")
        assert "other web sites" in page.content() or "application/json" in page.content()
    finally:
        evil.shutdown()
    assert [r[1] for r in rows(path)] == [None]  # nothing recorded


def test_the_token_leaves_the_address_bar_and_the_page_still_works(browser, session_file):
    port = free_port()
    process = start_server(session_file, port, "--token", "s3cret")

    def ready():
        request = urllib.request.Request(
            f"http://127.0.0.1:{port}/api/state", headers={"Authorization": "Bearer s3cret"}
        )
        with urllib.request.urlopen(request, timeout=30) as reply:
            return json.loads(reply.read())["pending"]

    try:
        wait_for(lambda: _try(ready))
        page = tablet(browser)
        page.goto(f"http://127.0.0.1:{port}/?token=s3cret")
        assert page.url == f"http://127.0.0.1:{port}/"
        page.wait_for_function("() => !document.getElementById('answer-a').disabled")
        page.click("#answer-a")
        page.wait_for_selector("text=Saved: Ride A")
        assert rows(session_file)[0][1] == "a"
        assert page.evaluate("() => document.cookie") == ""  # HttpOnly: no script reads it
        fresh = browser.new_page()
        fresh.goto(f"http://127.0.0.1:{port}/")
        assert "Open the full link" in fresh.content()
    finally:
        process.kill()
        process.wait()


PHONES = [{"width": 390, "height": 844}, {"width": 360, "height": 640}]
BUTTONS = ("#answer-a", "#answer-b", "#answer-none", "#undo")


def assert_buttons_in_view(page, state):
    viewport = page.viewport_size
    for selector in BUTTONS:
        box = page.eval_on_selector(
            selector,
            "e => { const r = e.getBoundingClientRect(); "
            "return {top: r.top, bottom: r.bottom, left: r.left, right: r.right, "
            "height: r.height, font: parseFloat(getComputedStyle(e).fontSize)}; }",
        )
        assert 0 <= box["top"] and box["bottom"] <= viewport["height"], (state, selector, box, viewport)
        assert 0 <= box["left"] and box["right"] <= viewport["width"], (state, selector, box)
        assert box["height"] >= 48 and box["font"] >= 16, (state, selector, box)


@pytest.mark.parametrize("viewport", PHONES, ids=lambda v: f"{v['width']}x{v['height']}")
def test_on_a_phone_the_answer_buttons_are_in_view_in_every_state(browser, planning_server, viewport, tmp_path):
    port, path = planning_server
    page = browser.new_page(viewport=viewport, has_touch=True, is_mobile=True)
    page.goto(f"http://127.0.0.1:{port}/")
    page.wait_for_function("() => !document.getElementById('answer-a').disabled")
    assert_buttons_in_view(page, "pair shown")
    screenshot(page, tmp_path, f"serve_phone_{viewport['width']}_pair.png")
    page.evaluate("() => window.scrollTo(0, 60)")
    before = page.evaluate("() => window.scrollY")
    held = []  # the answer's request is held back, so that the saving state can be seen
    page.route("**/api/answer", held.append)
    page.tap("#answer-a")
    page.wait_for_selector("text=Saving ...")
    assert_buttons_in_view(page, "saving")
    screenshot(page, tmp_path, f"serve_phone_{viewport['width']}_saving.png")
    while not held:
        page.wait_for_timeout(50)
    held[0].continue_()
    page.unroute("**/api/answer")
    page.wait_for_selector("text=Planning the next pair", timeout=10_000)
    assert page.evaluate("() => window.scrollY") == before  # the view kept its place
    assert_buttons_in_view(page, "planning")
    screenshot(page, tmp_path, f"serve_phone_{viewport['width']}_planning.png")
    page.wait_for_function("() => !document.getElementById('answer-a').disabled", timeout=120_000)
    page.tap("#undo")
    page.wait_for_selector("text=Tap again to undo")
    assert rows(path)[0][2] == 0  # one tap withdraws nothing
    page.tap("#undo")
    page.wait_for_selector("text=Last answer undone")
    assert_buttons_in_view(page, "after undo")
    assert rows(path)[0][2] == 1
    failed = {**http(port, "/api/state"), "planning": False, "error": "planning the next pair failed: test."}
    page.route("**/api/state", lambda route: route.fulfill(json=failed))  # the server reports an error
    page.wait_for_selector("text=Tap Undo to go back one answer")
    assert_buttons_in_view(page, "error")
    screenshot(page, tmp_path, f"serve_phone_{viewport['width']}_error.png")
    body_font = page.evaluate("() => parseFloat(getComputedStyle(document.body).fontSize)")
    assert body_font >= 16


def test_the_engineer_page_fits_1280_px(browser, planning_server):
    port, _ = planning_server
    tablet(browser).goto(f"http://127.0.0.1:{port}/")  # the passenger's page asks the first pair
    engineer = browser.new_page(viewport={"width": 1280, "height": 900})
    engineer.goto(f"http://127.0.0.1:{port}/engineer")
    engineer.wait_for_selector("text=theta a_x_pos")
    engineer.wait_for_selector("#pair td")
    box = "document.getElementById('pair').parentElement"
    assert engineer.evaluate(f"() => {box}.scrollWidth - {box}.clientWidth") <= 0  # the pair needs no sideways scroll
    assert engineer.evaluate("() => document.documentElement.scrollWidth") <= 1280


def test_in_a_study_each_passengers_page_answers_for_that_passenger_only(browser, study, tmp_path):
    from pkpbo.participant_study import study_tokens

    tokens = study_tokens(study)
    port = free_port()
    process = start_server(study, port)
    base = f"http://127.0.0.1:{port}"

    def ready():
        request = urllib.request.Request(
            f"{base}/p/P001/api/state", headers={"Authorization": f"Bearer {tokens['P001']}"}
        )
        with urllib.request.urlopen(request, timeout=30) as reply:
            return json.loads(reply.read())["pending"]

    try:
        wait_for(lambda: _try(ready))
        page = tablet(browser)
        page.goto(f"{base}/p/P001/?token={tokens['P001']}")
        assert page.url == f"{base}/p/P001/"  # the token left the address bar
        page.wait_for_function("() => !document.getElementById('answer-a').disabled")
        page.click("#answer-a")
        page.wait_for_selector("text=Saved: Ride A")
        assert rows(study / "passengers" / "P001.pkpbo")[0][1] == "a"
        # from passenger P001's page, with P001's cookie: P002's session is out of reach
        other = page.evaluate(
            """async () => {
                const read = await fetch("/p/P002/api/state");
                const answer = await fetch("/p/P002/api/answer", {method: "POST",
                    headers: {"Content-Type": "application/json"}, body: JSON.stringify({pair_id: 1, winner: "a"})});
                const overview = await fetch("/api/study");
                return [read.status, answer.status, overview.status];
            }"""
        )
        assert other == [401, 401, 401]
        assert rows(study / "passengers" / "P002.pkpbo") == []
        overview = browser.new_page(viewport={"width": 1280, "height": 900})
        overview.goto(f"{base}/?token={tokens['engineer']}")
        overview.wait_for_selector("#passengers td")
        text = overview.inner_text("#passengers")
        assert "P001" in text and "P002" in text
        overview.wait_for_function("() => document.getElementById('recommendations').naturalWidth > 0")  # the plot
        plot_right = overview.evaluate("() => document.getElementById('recommendations').getBoundingClientRect().right")
        assert plot_right <= 1280
        assert overview.evaluate("() => document.documentElement.scrollWidth") <= 1280
        screenshot(overview, tmp_path, "study-overview.png")
    finally:
        process.kill()
        process.wait()


def test_a_population_studys_overview_shows_whom_each_model_weighs_within_1280_px(browser, population_study):
    from pkpbo import participant_study

    folder, weights = population_study
    shown = participant_study.weights_text(weights, 2)
    port = free_port()
    process = start_server(folder, port)
    try:
        study_api = urllib.request.Request(
            f"http://127.0.0.1:{port}/api/study", headers={"Authorization": f"Bearer {_engineer(folder)}"}
        )
        wait_for(lambda: _try(lambda: urllib.request.urlopen(study_api, timeout=30).status == 200))
        overview = browser.new_page(viewport={"width": 1280, "height": 900})
        overview.goto(f"http://127.0.0.1:{port}/?token={_engineer(folder)}")
        overview.wait_for_selector("#passengers td")
        headers = overview.locator("#passengers th").all_inner_texts()
        assert headers == ["passenger", "answers", "pending pair", "recommended theta", "weighs", "pages"]
        first = overview.locator("#passengers tr").nth(1).locator("td").all_inner_texts()
        assert first[0] == "P001" and first[4] == shown and shown.startswith(("DM", "own answers"))
        assert overview.evaluate("() => document.documentElement.scrollWidth") <= 1280
    finally:
        process.kill()
        process.wait()


def _engineer(folder):
    from pkpbo.participant_study import study_tokens

    return study_tokens(folder)["engineer"]
