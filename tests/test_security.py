"""visemed serve's doors (docs/OPERATIONS.md, "Security"): bearer tokens
with roles and session globs, the token file re-read on SIGHUP, Origins,
refusing to listen beyond loopback without tokens, and TLS (wss://, https://)
with a self-signed certificate made by the openssl command and re-read on
SIGHUP.  The real daemon on loopback, real clients: python3-websockets and
Python's ssl module.  Every test starts its own daemon.

Debugging: VISEMED_SECURITY_TESTS=test_a,test_b runs only those.
"""
import json
import os
import shutil
import signal
import socket
import ssl
import struct
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(__file__))
import tap  # noqa: E402

import websockets  # noqa: E402  (Debian's python3-websockets, 10.x)

from serve_util import (  # noqa: E402
    TMP, VISEMED, Client, Daemon, arun, bearer, insecure_tls, refused, start_msg)

# Made for these tests; a real one: openssl rand -hex 32
PRODUCER = "3f1d6c0a9b8e7d2c5a4f3e2d1c0b9a8f7e6d5c4b3a291807f6e5d4c3b2a19080"
WATCHER = "watch-only-0123456789abcdef0123456789abcdef"
METRICS = "metrics-only-fedcba9876543210fedcba9876543210"
NPC = "npc-only-00112233445566778899aabbccddeeff"
ALL_TOKENS = (PRODUCER, WATCHER, METRICS, NPC)

TOKENS = [
    {"token": PRODUCER, "roles": ["produce", "watch", "metrics"]},
    {"token": WATCHER, "roles": ["watch"]},
    {"token": METRICS, "roles": ["metrics"]},
    {"token": NPC, "roles": ["produce", "watch"], "sessions": ["npc-*", "boss"]},
]


def tone(rate=16000, dur_s=0.5):
    """A quiet sawtooth-ish tone, s16le: something for the analyser."""
    n = int(rate * dur_s)
    return struct.pack(f"<{n}h", *(((i * 7) % 200 - 100) * 20 for i in range(n)))


async def produce(d, session, ssl_ctx=None, **kw):
    """start (asap), half a second of audio, end: every frame arrives and
    `ended` counts them.  Returns the number of frames."""
    c = await Client.open(d.url(session), ssl=ssl_ctx, **kw)
    await c.send(start_msg(16000, "asap"))
    await c.next("ready")
    await c.send(tone())
    await c.send({"type": "end"})
    ended = await c.next("ended")
    frames = c.frames()
    assert frames and len(frames) == ended["frames"], (len(frames), ended)
    await c.close()
    return len(frames)


def assert_no_secret_logged(d):
    err = d.stderr()
    for t in ALL_TOKENS:
        assert t not in err, "a token was written to the log"


def run_serve(*args, config=None, timeout=30):
    """visemed serve that is expected to refuse to start: (status, stderr)."""
    cmd = [VISEMED, "serve", "--port", "0", *args]
    if config is not None:
        path = os.path.join(tempfile.mkdtemp(dir=TMP), "visemed.json")
        with open(path, "w") as f:
            json.dump(config, f)
        cmd += ["--config", path]
    r = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                       timeout=timeout)
    return r.returncode, r.stderr


# ---------------------------------------------------------------------------
# Tokens

def test_missing_or_wrong_token_401():
    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        url = d.url("s1")

        async def go():
            assert await refused(url) == 401
            assert await refused(url, extra_headers=bearer("not-a-token")) == 401
            assert await refused(url, extra_headers={"Authorization": "Basic " + PRODUCER}) == 401
            assert await refused(url + "?access_token=not-a-token") == 401
            assert await refused(url + "?access_token=" + PRODUCER[:-1]) == 401
            assert await refused(url + "?access_token=" + PRODUCER + "0") == 401
            # the right token, either way
            assert await produce(d, "s1", extra_headers=bearer(PRODUCER)) > 0
            c = await Client.open(url + "?access_token=" + PRODUCER)
            await c.send(start_msg(16000, "asap"))
            await c.next("ready")
            await c.close()
        arun(go())
        assert d.http("/healthz")[0] == 200  # open to anyone
        status, body, _ = d.http("/metrics")
        assert status == 401 and "token" in body, (status, body)
        assert d.http("/metrics", token="not-a-token")[0] == 401
        assert d.http("/metrics", token=WATCHER)[0] == 403
        assert d.http("/metrics", token=NPC)[0] == 403
        assert d.http("/metrics", token=METRICS)[0] == 200
        assert d.http("/metrics?access_token=" + METRICS)[0] == 200
        m = d.metrics()
        assert m["visemed_upgrades_refused_unauthorized_total"] == 6, m
        assert_no_secret_logged(d)


def test_roles():
    """A watch-only token watches, and is refused as soon as it sends
    anything; a token with neither watch nor produce cannot connect."""
    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        async def go():
            watcher = await Client.open(d.url("show"), extra_headers=bearer(WATCHER))
            producer = await Client.open(d.url("show"), extra_headers=bearer(PRODUCER))
            await producer.send(start_msg(16000, "asap"))
            await producer.next("ready")
            await watcher.next("ready")  # it watches
            await producer.send(tone())
            await producer.send({"type": "end"})
            ended = await watcher.next("ended")
            assert ended["frames"] > 0 and watcher.frames()

            await watcher.send(start_msg(16000))
            m = await watcher.error("forbidden", fatal=True)
            assert "produce" in m["message"], m
            await watcher.wait_closed()

            w2 = await Client.open(d.url("show"), extra_headers=bearer(WATCHER))
            await w2.send(tone())  # binary counts too
            await w2.error("forbidden", fatal=True)
            await w2.wait_closed()

            m_only = await Client.open(d.url("show"), extra_headers=bearer(METRICS))
            await m_only.error("forbidden", fatal=True)
            await m_only.wait_closed()

            # the producer was not disturbed
            await producer.send(start_msg(16000, "asap"))
            await producer.next("ready")
            await producer.close()
        arun(go())
        assert d.rejected().get("forbidden") == 3, d.rejected()
        assert_no_secret_logged(d)


def test_session_globs():
    with Daemon({"auth": {"tokens": TOKENS}}, token=PRODUCER) as d:
        async def go():
            for sid in ("npc-1", "npc-guard.7", "boss"):
                assert await produce(d, sid, extra_headers=bearer(NPC)) > 0, sid
            for sid in ("npc", "boss2", "player-npc-1", "mic"):
                c = await Client.open(d.url(sid), extra_headers=bearer(NPC))
                m = await c.error("forbidden", fatal=True)
                assert sid in m["message"], m
                await c.wait_closed()
            assert await produce(d, "player", extra_headers=bearer(PRODUCER)) > 0
        arun(go())
        m = d.metrics()
        assert d.rejected(m).get("forbidden") == 4, d.rejected(m)
        # a refused session id was not created
        assert m["visemed_sessions"] <= 4, m["visemed_sessions"]


def test_sighup_rereads_token_file():
    tdir = tempfile.mkdtemp(dir=TMP)
    tfile = os.path.join(tdir, "tokens.json")
    first, second = "first-token-aaaaaaaaaaaaaaaaaaaa", "second-token-bbbbbbbbbbbbbbbbbbbb"

    def write_tokens(text):
        with open(tfile + ".new", "w") as f:
            f.write(text)
        os.replace(tfile + ".new", tfile)

    write_tokens("// issued by hand\n" + json.dumps(
        [{"token": first, "roles": ["produce", "watch", "metrics"]}]))
    with Daemon({"auth": {"token_file": tfile}}, token=first) as d:
        async def go():
            assert await produce(d, "a", extra_headers=bearer(first)) > 0
            assert await refused(d.url("a"), extra_headers=bearer(second)) == 401
            kept = await Client.open(d.url("kept"), extra_headers=bearer(first))

            write_tokens(json.dumps([{"token": second, "roles": ["produce", "watch", "metrics"]}]))
            at = len(d.stderr())
            d.proc.send_signal(signal.SIGHUP)
            line = await d.await_log("visemed: reload", after=at)
            assert "reloaded" in line and "tokens (1, token_file read)" in line, line
            assert await produce(d, "b", extra_headers=bearer(second)) > 0
            assert await refused(d.url("b"), extra_headers=bearer(first)) == 401
            # a connection of the removed token is closed: revoked
            await kept.error("forbidden", fatal=True)
            await kept.wait_closed(5)

            # a bad file keeps the running tokens, and says why
            write_tokens('[{"token": "x", "roles": ["sing"]}]')
            at = len(d.stderr())
            d.proc.send_signal(signal.SIGHUP)
            line = await d.await_log("visemed: reload", after=at)
            assert "reload failed" in line and "tokens[0].roles" in line and tfile in line, line
            assert await produce(d, "c", extra_headers=bearer(second)) > 0
            assert await refused(d.url("c"), extra_headers=bearer("x")) == 401
        d.token = second
        arun(go())
        err = d.stderr()
        assert first not in err and second not in err


def test_bad_auth_config_refuses_to_start():
    cases = [
        ({"auth": {"tokens": [{"token": PRODUCER, "roles": ["sing"]}]}}, "auth.tokens[0].roles"),
        ({"auth": {"tokens": [{"token": "has space", "roles": ["watch"]}]}},
         "auth.tokens[0].token"),
        ({"auth": {"tokens": [{"token": PRODUCER, "roles": ["watch"]},
                              {"token": PRODUCER, "roles": ["produce"]}]}}, "the same token"),
        ({"auth": {"token_file": os.path.join(TMP, "no-such-tokens.json")}},
         "no-such-tokens.json"),
        ({"allowed_origins": ["https://example.org/app"]}, "allowed_origins"),
        ({"tls": {"cert": "only-a-cert.pem"}}, "tls"),
    ]
    for config, want in cases:
        rc, err = run_serve(config=config)
        assert rc != 0 and want in err, (config, rc, err)
        for t in ALL_TOKENS:
            assert t not in err, "a token in an error message"


# ---------------------------------------------------------------------------
# Origins

def test_origins():
    with Daemon({"allowed_origins": ["https://app.example.org", "http://localhost:8080"]}) as d:
        own = f"http://127.0.0.1:{d.port}"

        async def go():
            for origin in ("https://app.example.org", "http://localhost:8080", own):
                c = await Client.open(d.url("o"), origin=origin)
                await c.send(start_msg(16000, "asap"))
                await c.next("ready")
                await c.close()
            for origin in ("https://evil.example.org", "https://app.example.org:8443",
                           "http://app.example.org", "null", f"http://127.0.0.1:{d.port + 1}"):
                assert await refused(d.url("o"), origin=origin) == 403, origin
            assert await produce(d, "native") > 0  # no Origin: a native client
        arun(go())
        assert d.metrics()["visemed_upgrades_refused_forbidden_total"] == 5
    with Daemon({}) as d:  # by default only the daemon's own pages
        async def go2():
            assert await refused(d.url("o"), origin="https://app.example.org") == 403
            c = await Client.open(d.url("o"), origin=f"http://127.0.0.1:{d.port}")
            await c.close()
        arun(go2())


# ---------------------------------------------------------------------------
# Listening beyond loopback

def test_non_loopback_needs_tokens():
    rc, err = run_serve("--address", "0.0.0.0")
    assert rc != 0 and "not a loopback address" in err and "auth.tokens" in err, (rc, err)
    with Daemon({"listen": {"address": "0.0.0.0"}, "auth": {"allow_unauthenticated": True}},
                name="open") as d:
        assert "warning: listening on 0.0.0.0 without tokens" in d.stderr()
        assert arun(produce(d, "s")) > 0
    with Daemon({"listen": {"address": "0.0.0.0"}, "auth": {"tokens": TOKENS}},
                token=PRODUCER, name="tokens") as d:
        assert "warning" not in d.stderr()
        assert arun(refused(d.url("s"))) == 401
    for loopback in ("127.0.0.1",):
        with Daemon({"listen": {"address": loopback}}, name="loop") as d:
            assert "warning" not in d.stderr(), d.stderr()


# ---------------------------------------------------------------------------
# TLS

def make_cert(dir_, name, cn):
    """A self-signed certificate and key (openssl req): their paths."""
    if not shutil.which("openssl"):
        raise tap.Skip("no openssl command (scripts/packages: openssl)")
    cert, key = os.path.join(dir_, name + ".crt"), os.path.join(dir_, name + ".key")
    r = subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                        "-subj", f"/CN={cn}", "-keyout", key, "-out", cert],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return cert, key


def served_cert(port):
    """The DER certificate a new TLS connection to the port is given."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        with insecure_tls().wrap_socket(s, server_hostname="localhost") as t:
            return t.getpeercert(binary_form=True)


def der(path):
    with open(path) as f:
        return ssl.PEM_cert_to_DER_cert(f.read())


def test_tls_end_to_end():
    tdir = tempfile.mkdtemp(dir=TMP)
    cert, key = make_cert(tdir, "a", "localhost")
    with Daemon({"tls": {"cert": cert, "key": key}, "auth": {"tokens": TOKENS}},
                token=PRODUCER, tls=True) as d:
        assert "wss://" in d.stderr()
        status, body, _ = d.http("/healthz")
        assert (status, body) == (200, "ok\n"), (status, body)
        assert d.http("/metrics", token=PRODUCER)[0] == 200
        if shutil.which("curl"):
            r = subprocess.run(["curl", "-sk", f"https://127.0.0.1:{d.port}/healthz"],
                               capture_output=True, text=True, timeout=30)
            assert r.stdout == "ok\n", (r.returncode, r.stdout, r.stderr)
        assert served_cert(d.port) == der(cert)
        ctx = insecure_tls()
        n = arun(produce(d, "tls", ssl_ctx=ctx, extra_headers=bearer(PRODUCER)))
        assert n > 0
        assert arun(refused(d.url("tls"), ssl=ctx)) == 401
        # plain HTTP on the TLS port gets no answer
        try:
            with socket.create_connection(("127.0.0.1", d.port), timeout=10) as s:
                s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
                got = s.recv(100)
        except OSError:
            got = b""
        assert not got.startswith(b"HTTP/1.1 200"), got


def test_tls_sighup_new_certificate():
    tdir = tempfile.mkdtemp(dir=TMP)
    cert, key = make_cert(tdir, "live", "first")
    second = make_cert(tdir, "second", "second")
    with Daemon({"tls": {"cert": cert, "key": key}}, tls=True) as d:
        assert served_cert(d.port) == der(cert)
        ctx = insecure_tls()

        async def go():
            before = await Client.open(d.url("s"), ssl=ctx)
            shutil.copy(second[0], cert)  # renewed in place, as certbot does
            shutil.copy(second[1], key)
            at = len(d.stderr())
            d.proc.send_signal(signal.SIGHUP)
            line = await d.await_log("visemed: reload", after=at)
            assert "the certificate for new connections" in line, line
            assert served_cert(d.port) == der(second[0])
            # the connection made before carries on
            await before.send(start_msg(16000, "asap"))
            await before.next("ready")
            await before.close()
            assert await produce(d, "after", ssl_ctx=ctx) > 0

            # a broken certificate keeps the running one
            with open(cert, "w") as f:
                f.write("not a certificate\n")
            at = len(d.stderr())
            d.proc.send_signal(signal.SIGHUP)
            line = await d.await_log("visemed: reload", after=at)
            assert "reload failed" in line and "tls.cert" in line, line
            assert served_cert(d.port) == der(second[0])
            assert await produce(d, "still", ssl_ctx=ctx) > 0
        arun(go())


def test_tls_bad_files_refuse_to_start():
    tdir = tempfile.mkdtemp(dir=TMP)
    cert, key = make_cert(tdir, "a", "a")
    _, other_key = make_cert(tdir, "b", "b")
    missing = os.path.join(tdir, "missing.crt")
    rc, err = run_serve(config={"tls": {"cert": missing, "key": key}})
    assert rc != 0 and "tls.cert" in err and "No such file" in err, (rc, err)
    rc, err = run_serve(config={"tls": {"cert": cert, "key": other_key}})
    assert rc != 0 and "tls.key" in err, (rc, err)
    rc, err = run_serve(config={"tls": {"cert": key, "key": key}})
    assert rc != 0 and "tls.cert" in err, (rc, err)
    if os.geteuid() != 0:
        os.chmod(key, 0)
        rc, err = run_serve(config={"tls": {"cert": cert, "key": key}})
        assert rc != 0 and "tls.key" in err and "Permission denied" in err, (rc, err)


TESTS = [test_missing_or_wrong_token_401, test_roles, test_session_globs,
         test_sighup_rereads_token_file, test_bad_auth_config_refuses_to_start, test_origins,
         test_non_loopback_needs_tokens, test_tls_end_to_end, test_tls_sighup_new_certificate,
         test_tls_bad_files_refuse_to_start]
if os.environ.get("VISEMED_SECURITY_TESTS"):
    TESTS = [t for t in TESTS if t.__name__ in os.environ["VISEMED_SECURITY_TESTS"].split(",")]
tap.run(TESTS)
