"""Who may use the page: the flags, the token, the Host and Origin checks, POST-only commands."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import pytest

from conftest import make_run
from flocking.base.errors import UsageError
from flocking.ui.security import check_access, host_ok, origin_ok


def test_flags():
    assert check_access("127.0.0.1", None, "--host", "--token") is None
    assert len(check_access("0.0.0.0", "random", "--host", "--token")) >= 16
    with pytest.raises(UsageError, match="--host.*not loopback"):
        check_access("0.0.0.0", None, "--host", "--token")
    with pytest.raises(UsageError, match="--token.*at least 16"):
        check_access("127.0.0.1", "short", "--host", "--token")


def test_host_and_origin_rules():
    assert host_ok("127.0.0.1:8000", "127.0.0.1", 8000, None)
    assert host_ok("localhost:8000", "127.0.0.1", 8000, None)
    assert not host_ok("evil.example:8000", "127.0.0.1", 8000, None)  # DNS rebinding
    assert host_ok("evil.example:8000", "0.0.0.0", 8000, "a-token-of-16-bytes")
    assert origin_ok("http://127.0.0.1:8000", "127.0.0.1:8000")
    assert not origin_ok("http://evil.example", "127.0.0.1:8000")
    assert not origin_ok(None, "127.0.0.1:8000")


def _status(url, data=None, headers=None, method=None):
    req = urllib.request.Request(url, data=data, headers=headers or {}, method=method)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_the_token_is_required_of_every_request(servers, tmp_path):
    from flocking.ui.runs import open_runs

    token = "0123456789abcdef-token"
    s = servers(runs=open_runs([str(make_run(tmp_path / "r"))]), token=token)
    base = f"http://127.0.0.1:{s.port}"
    for path in ("/", "/static/app.js", "/api/session", "/api/run/0/chunk/0"):
        assert _status(base + path) == 401
        assert _status(base + path + "?token=wrong-wrong-wrong") == 401
        assert _status(base + path + f"?token={token}") == 200
    assert _status(base + "/api/session", headers={"X-Flocking-Token": token}) == 200
    assert len(s.refusals) == 8


def test_commands_are_post_only_from_the_page_origin(servers, tmp_path):
    from flocking.ui.runs import open_runs

    s = servers(runs=open_runs([str(make_run(tmp_path / "r"))]))
    url = f"http://127.0.0.1:{s.port}/api/command"
    body = json.dumps({"command": "land_all"}).encode()
    assert _status(url) == 405
    assert _status(url, body, {"Origin": "http://evil.example"}, "POST") == 403
    assert _status(url, body, {}, "POST") == 403
    assert _status(f"http://127.0.0.1:{s.port}/", headers={"Host": "evil.example:80"}) == 403
    assert len(s.refusals) == 4
