import pytest

pytest.importorskip("starlette", reason="pkpbo serve needs the 'web' extra")

from pkpbo.web.app import served_names  # noqa: E402
from pkpbo.web.security import MAX_BODY_BYTES, host_name  # noqa: E402
from tests.pkpbo.web.conftest import LOCAL  # noqa: E402
from tests.pkpbo.web.test_app import pending, rows  # noqa: E402

EVIL = "http://evil.example"


def answer(client, pair, **kwargs):
    kwargs.setdefault("json", {"pair_id": pair["pair_id"], "winner": "a"})
    return client.post("/api/answer", **kwargs)


@pytest.mark.parametrize(
    "kwargs, status, match",
    [
        ({"headers": {"Origin": EVIL}}, 403, "other web sites"),
        ({"headers": {"Sec-Fetch-Site": "cross-site"}}, 403, "other web sites"),
        ({"headers": {"Host": "evil.example"}}, 421, "does not answer to the name 'evil.example'"),
        ({"headers": {"Host": "rebound.example:8000", "Origin": "http://rebound.example:8000"}}, 421, "rebound"),
        (
            {"content": b'{"pair_id": PAIR, "winner": "a"}', "headers": {"Content-Type": "text/plain"}},
            415,
            "application/json",
        ),
        (
            {
                "content": b"pair_id=PAIR&winner=a",
                "headers": {
                    "Content-Type": "application/x-www-form-urlencoded",
                    "Origin": EVIL,
                    "Sec-Fetch-Site": "cross-site",
                },
            },
            403,
            "other web sites",
        ),
        (
            {"content": b"pair_id=PAIR&winner=a", "headers": {"Content-Type": "application/x-www-form-urlencoded"}},
            415,
            "application/json",
        ),
        ({"content": b" " * (MAX_BODY_BYTES + 1), "headers": {"Content-Type": "application/json"}}, 413, "larger"),
    ],
)
def test_requests_from_elsewhere_are_refused_and_record_nothing(served, session_file, kwargs, status, match):
    _, client = served
    pair = pending(client)
    if "content" in kwargs:
        kwargs = {**kwargs, "content": kwargs["content"].replace(b"PAIR", str(pair["pair_id"]).encode())}
    before = rows(session_file)
    reply = answer(client, pair, **kwargs)
    assert reply.status_code == status and match in reply.json()["error"]
    assert rows(session_file) == before
    assert reply.headers["x-content-type-options"] == "nosniff"  # refusals carry the headers too


def test_a_body_without_its_length_is_cut_off_at_the_limit(served, session_file):
    _, client = served
    pair = pending(client)
    before = rows(session_file)

    def chunks():  # streamed: no Content-Length for the middleware to check
        yield b'{"pair_id": %d, "winner": "a", "pad": "' % pair["pair_id"]
        for _ in range(MAX_BODY_BYTES // 1024 + 1):
            yield b"x" * 1024
        yield b'"}'

    reply = client.post("/api/answer", content=chunks(), headers={"Content-Type": "application/json"})
    assert reply.status_code == 413 and "larger" in reply.json()["error"], reply.json()
    assert rows(session_file) == before


def test_own_pages_and_page_navigations_from_elsewhere_pass(served):
    _, client = served
    pair = pending(client)
    assert answer(client, pair, headers={"Origin": LOCAL, "Sec-Fetch-Site": "same-origin"}).status_code == 200
    # a link in a message or a QR code opens the page itself, not the API
    link = {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "navigate"}
    assert client.get("/", headers=link).status_code == 200
    assert client.get("/api/state", headers={"Sec-Fetch-Site": "cross-site"}).status_code == 403
    for name in ("localhost", "[::1]"):
        assert client.get("/api/state", headers={"Host": f"{name}:8000"}).status_code == 200


def test_every_response_carries_the_security_headers(served):
    _, client = served
    for url in ("/", "/engineer", "/api/state", "/passenger.js", "/favicon.ico"):
        reply = client.get(url)
        assert reply.status_code == 200, url
        policy = reply.headers["content-security-policy"]
        assert (
            "script-src 'self'" in policy
            and "frame-ancestors 'none'" in policy
            and "unsafe-inline" not in (policy.split("script-src")[1].split(";")[0])
        )
        assert reply.headers["x-content-type-options"] == "nosniff"
        assert reply.headers["referrer-policy"] == "no-referrer" and reply.headers["cache-control"] == "no-store"
    assert "<script>" not in client.get("/").text and "<script>" not in client.get("/engineer").text  # no inline script


def test_host_names_and_the_names_served():
    assert host_name("127.0.0.1:8000") == "127.0.0.1" and host_name("[::1]:8000") == "::1"
    assert host_name("LOCALHOST") == "localhost" and host_name("::1") == "::1"
    names, shown = served_names("127.0.0.1")
    assert "localhost" in names and shown == "127.0.0.1"
    names, shown = served_names("0.0.0.0")
    assert "127.0.0.1" in names and shown in names and shown != "0.0.0.0"
