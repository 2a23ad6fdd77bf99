"""Ended session documents served gzipped from a head compressed once (``api/gzipped.py``).

The reference is Python's own ``gzip``/``zlib`` decompression, and the same document read
uncompressed from the real server. Both ways deflate with ISA-L (``isal``), checked against
its own compression of the plain text (zlib's differs).
"""

from __future__ import annotations

import gzip
import json
import os
import threading
import time
import zlib

import httpx
import pytest
from isal import isal_zlib

from pidlab.api.gzipped import LEVEL, CompressedHead, HeadCache
from pidlab.api.routes import sessions as session_routes

from .support import LiveServer, deadline_loop, wait_until_done


@pytest.mark.parametrize("tail_size", [0, 1, 200, 65535, 65536, 200_000])
def test_a_compressed_head_and_a_stored_tail_are_one_gzip_stream(tail_size: int) -> None:
    head = b'{"episodes":[' + b"1.25," * 20_000 + os.urandom(3000)
    tail = os.urandom(tail_size)
    stream = CompressedHead(head).finish(tail)
    assert gzip.decompress(stream) == head + tail
    d = zlib.decompressobj(16 + zlib.MAX_WBITS)  # one member, nothing after its trailer
    assert d.decompress(stream) == head + tail and d.eof and d.unused_data == b""
    assert len(stream) < len(head) // 2 + tail_size + 100  # the head is compressed


def test_the_cache_keeps_heads_within_its_budget() -> None:
    heads = [os.urandom(2000) for _ in range(9)]  # random: each compresses to one size
    size = CompressedHead(heads[0]).nbytes
    cache = HeadCache(budget=8 * size)  # room for eight (none may take over an eighth)
    first = cache.get("a", heads[0])
    assert cache.get("a", b"ignored: the key's head is kept") is first
    kept = [cache.get(i, h) for i, h in enumerate(heads[1:8])]
    assert cache.get("a", heads[0]) is first  # eight fit
    cache.get(8, heads[8])  # the ninth pushes out the least recently used: key 0
    assert cache.get("a", heads[0]) is first and cache.get(1, heads[2]) is kept[1]
    assert cache.get(0, heads[1]) is not kept[0]
    assert gzip.decompress(cache.get("a", heads[0]).finish(b"}")) == heads[0] + b"}"
    too_big = HeadCache(budget=8 * size - 8)  # an eighth is less than one head: none kept
    assert too_big.get("b", heads[0]) is not too_big.get("b", heads[0])


@pytest.mark.parametrize("kept", [True, False], ids=["kept", "too-large-to-keep"])
def test_a_second_reader_waits_for_the_head_being_compressed(kept: bool) -> None:
    """Two threads asking for one key at once: the head is compressed once, and both get
    that one, whether the cache keeps it or not (without the wait, the second would
    compress its own)."""
    head = os.urandom(48 * 2**20)  # tens of milliseconds to deflate
    cache = HeadCache(budget=16 * len(head) if kept else 2**20)
    got: list[CompressedHead] = []
    first = threading.Thread(target=lambda: got.append(cache.get("k", head)))
    first.start()
    time.sleep(0.003)  # the first one is compressing now
    second = cache.get("k", head)
    first.join()
    assert got == [second] and got[0] is second
    assert gzip.decompress(second.finish(b"")) == head
    assert (cache.get("k", head) is second) == kept


def _raw(client: httpx.Client, path: str, encoding: str) -> tuple[httpx.Headers, bytes]:
    """The response's headers and its body as sent (not decoded)."""
    r = client.send(client.build_request("GET", path, headers={"Accept-Encoding": encoding}),
                    stream=True)
    body = b"".join(r.iter_raw())
    r.close()
    assert r.status_code == 200
    return r.headers, body


def test_an_ended_session_is_served_gzipped_to_each_reader(server: LiveServer) -> None:
    owner, other = server.client(), server.client()
    sid = owner.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 5}).json()["id"]
    wait_until_done(owner, sid)
    path = f"/api/sessions/{sid}"
    headers, plain = _raw(owner, path, "identity")
    assert "content-encoding" not in headers
    for _ in range(2):  # the second read uses the kept head
        headers, zipped = _raw(owner, path, "gzip")
        assert headers["content-encoding"] == "gzip"
        assert "accept-encoding" in headers["vary"].lower()
        assert int(headers["content-length"]) == len(zipped)
        assert len(zipped) < len(plain) // 2
        assert gzip.decompress(zipped) == plain
    # another reader: the same head, their own fields after it
    mine = json.loads(plain)
    theirs = json.loads(gzip.decompress(_raw(other, path, "gzip")[1]))
    assert mine["mine"] is True and theirs["mine"] is False
    assert {k: v for k, v in theirs.items() if k != "mine"} == \
        {k: v for k, v in mine.items() if k != "mine"}
    # renaming changes the tail only; the head (same version) is reused
    assert owner.patch(path, json={"name": "run A"}).status_code == 200
    assert json.loads(gzip.decompress(_raw(owner, path, "gzip")[1]))["name"] == "run A"
    assert owner.get(path).json() == {**mine, "name": "run A"}  # httpx decodes it itself


def _isal_gzip(text: bytes) -> bytes:
    deflate = isal_zlib.compressobj(LEVEL, isal_zlib.DEFLATED, 16 + isal_zlib.MAX_WBITS)
    return deflate.compress(text) + deflate.flush()


def _zlib_gzip(text: bytes) -> bytes:
    deflate = zlib.compressobj(LEVEL, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
    return deflate.compress(text) + deflate.flush()


def test_a_compressed_head_is_deflated_by_isal() -> None:
    head = b'{"episodes":[' + b"0.123456789," * 5000
    deflate = isal_zlib.compressobj(LEVEL, isal_zlib.DEFLATED, -isal_zlib.MAX_WBITS)
    start = deflate.compress(head) + deflate.flush(isal_zlib.Z_SYNC_FLUSH)
    stream = CompressedHead(head).finish(b"]}")
    assert stream[10:].startswith(start)  # after the gzip header
    deflate = zlib.compressobj(LEVEL, zlib.DEFLATED, -zlib.MAX_WBITS)
    assert not stream[10:].startswith(deflate.compress(head) + deflate.flush(zlib.Z_SYNC_FLUSH))


def test_the_app_gzips_other_responses_with_isal(server: LiveServer) -> None:
    """Any large response (here the OpenAPI schema) goes through the app's middleware:
    byte for byte ISA-L's gzip of the plain text, not zlib's, and readable by ``gzip``."""
    client = server.client()
    headers, plain = _raw(client, "/openapi.json", "identity")
    assert "content-encoding" not in headers and len(plain) > 10_000
    headers, zipped = _raw(client, "/openapi.json", "gzip")
    assert headers["content-encoding"] == "gzip" and int(headers["content-length"]) == len(zipped)
    assert gzip.decompress(zipped) == plain
    assert zipped == _isal_gzip(plain) != _zlib_gzip(plain)
    small = _raw(client, "/api/health", "gzip")[0]  # under the minimum size: sent as it is
    assert "content-encoding" not in small


def test_a_just_ended_sessions_head_is_compressed_before_its_first_read(server: LiveServer
                                                                       ) -> None:
    """As a session ends, its worker compresses the document's head for the first gzip
    reader (``prepare_ended``): here it is in the cache although nobody read the document
    gzipped, and the first gzip read is that head plus the reader's tail."""
    client = server.client()
    answer = client.post("/api/sessions", params={"wait": 30},
                         json={"plant": "catamaran", "max_episodes": 5},
                         headers={"Accept-Encoding": "identity"})
    assert answer.status_code == 201 and "content-encoding" not in answer.headers
    sid = answer.json()["id"]
    head = server.app.state.store.sessions.head(sid)
    cache = session_routes._COMPRESSED
    assert head is not None
    for _ in deadline_loop(30):
        if (sid, head.updated_at) in cache._items:
            break
    prepared = cache._items[(sid, head.updated_at)]
    zipped = _raw(client, f"/api/sessions/{sid}", "gzip")[1]
    assert zipped.startswith(prepared._start)
    assert json.loads(gzip.decompress(zipped)) == answer.json()
