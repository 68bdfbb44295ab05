"""The reverse proxy example (``examples/Caddyfile``): HTTPS with HSTS in front of ``sparc serve``,
the client's address and scheme believed from the proxy only, event streams passed on unbuffered.

Runs Caddy (Debian's ``caddy``) with the example file as shipped, on free ports, its own internal
certificate authority in a temporary folder, and checks the certificate against that authority's
root. Skips where Caddy is not installed, and fails instead under ``REQUIRE_CADDY=1`` (CI).
"""

from __future__ import annotations

import os
import shutil
import ssl
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app.config import Settings
from app.server import ServerThread, free_port
from tests.conftest import required
from tests.web.conftest import PASSWORD, add_user, bearer

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "Caddyfile"


def trusting(root: Path) -> ssl.SSLContext:
    """TLS that trusts Caddy's internal authority only."""
    return ssl.create_default_context(cafile=str(root))


@pytest.fixture
def caddy() -> str:
    found = shutil.which("caddy")
    if found is None:
        message = "Caddy is not installed (Debian: apt-get install caddy)"
        if required("caddy"):
            pytest.fail(message + " and REQUIRE_CADDY=1")
        pytest.skip(message)
    return found


@pytest.fixture
def proxied(caddy: str, settings: Settings, tmp_path: Path) -> Iterator[tuple[str, Path, ServerThread]]:
    """``sparc serve`` (in a thread) trusting loopback's proxy, and Caddy in front of it."""
    server = ServerThread(settings.model_copy(update={"trusted_proxies": ("127.0.0.1",)})).start()
    https_port = free_port()
    env = {
        **os.environ,
        "XDG_DATA_HOME": str(tmp_path / "caddy-data"),
        "XDG_CONFIG_HOME": str(tmp_path / "caddy-config"),
        "SPARC_SITE": "localhost",
        "SPARC_UPSTREAM": f"127.0.0.1:{server.port}",
        "SPARC_HTTPS_PORT": str(https_port),
        "SPARC_HTTP_PORT": str(free_port()),
    }
    log = (tmp_path / "caddy.log").open("wb")
    proc = subprocess.Popen(
        [caddy, "run", "--config", str(EXAMPLE), "--adapter", "caddyfile"], env=env, stdout=log, stderr=log
    )
    root = tmp_path / "caddy-data" / "caddy" / "pki" / "authorities" / "local" / "root.crt"
    url = f"https://localhost:{https_port}"
    try:
        deadline = time.monotonic() + 30
        while True:  # Caddy makes its authority and the site's certificate, then listens
            try:
                if root.exists():
                    httpx.get(f"{url}/login", verify=trusting(root), timeout=2)
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or proc.poll() is not None:
                raise AssertionError("Caddy did not start: " + (tmp_path / "caddy.log").read_text()[-2000:])
            time.sleep(0.2)
        yield url, root, server
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)  # the example's grace period for open streams is 3 s
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
            raise
        log.close()
        server.stop()


def test_https_with_hsts_and_the_proxys_scheme_believed(
    proxied: tuple[str, Path, ServerThread], settings: Settings
) -> None:
    url, root, _server = proxied
    add_user(settings, "ada", "trainee", PASSWORD)
    with httpx.Client(base_url=url, verify=trusting(root), timeout=10) as browser:
        page = browser.get("/login")
        assert page.status_code == 200
        assert page.headers["strict-transport-security"].startswith("max-age=")
        r = browser.post(
            "/login",
            data={"username": "ada", "password": PASSWORD, "next": "/"},
            headers={"Origin": url},
            follow_redirects=False,
        )
        assert r.status_code == 303, r.text
        # The server saw HTTPS (the proxy's X-Forwarded-Proto, believed from a trusted proxy): the
        # sign-in cookie is marked Secure though sparc serve itself spoke plain HTTP.
        assert "secure" in r.headers["set-cookie"].lower()


def test_a_client_cannot_pick_its_address_through_the_proxy(
    proxied: tuple[str, Path, ServerThread], settings: Settings
) -> None:
    """The sign-in limits count the address the proxy saw: a forged X-Forwarded-For sent through
    it is replaced by Caddy, so five bad tries "from" five made-up addresses are five tries from
    one client, and its sixth is refused."""
    url, root, _server = proxied
    add_user(settings, "ada", "trainee", PASSWORD)
    with httpx.Client(base_url=url, verify=trusting(root), timeout=10) as http:
        for i in range(5):
            bad = {"username": "ada", "password": "wrong password!", "next": "/"}
            r = http.post("/login", data=bad, headers={"X-Forwarded-For": f"203.0.113.{i}", "Origin": url})
            assert r.status_code == 401, r.status_code
        sixth = {"username": "ada", "password": "wrong again", "next": "/"}
        r = http.post("/login", data=sixth, headers={"X-Forwarded-For": "198.51.100.7", "Origin": url})
        assert r.status_code == 429 and int(r.headers["retry-after"]) > 0, r.status_code


def test_event_streams_pass_through_unbuffered(
    proxied: tuple[str, Path, ServerThread], settings: Settings
) -> None:
    url, root, _server = proxied
    token = add_user(settings, "ada", "trainee", PASSWORD)
    with httpx.Client(base_url=url, verify=trusting(root), timeout=10, headers=bearer(token)) as http:
        sid = http.post("/api/sessions", json={"learner": "random", "countdown_s": None}).json()["id"]
        with http.stream("GET", f"/api/sessions/{sid}/events") as stream:
            assert stream.status_code == 200
            assert stream.headers["content-type"].startswith("text/event-stream")
            lines = stream.iter_lines()
            first = next(line for line in lines if line.startswith("event:"))
            assert first == "event: snapshot"  # arrived before the stream ended: not buffered
