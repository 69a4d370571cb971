"""A real S3 API on loopback for the tests and benchmarks: moto's server mode, reached by s3fs over HTTP.

moto's server builds an object's whole content for every GET and then slices the range asked for
(measured 2026-12-20: 161 ms for a 1 kB range of a 200 MB object, 12 ms of a 1 MB one), where S3 serves
a range at the range's cost. :func:`ranged_reads` serves GETs from moto's buffer by range instead (a
benchmark of fdtde's range reads would otherwise measure moto's copies), once the objects are
uploaded; the tests use moto as it is.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator


class _Ranges:
    """An object's bytes read by range from moto's buffer (what S3 does), not built whole."""

    def __init__(self, key) -> None:
        self.key = key

    def __len__(self) -> int:
        return self.key.size

    def __getitem__(self, s: slice) -> bytes:
        start, stop, _ = s.indices(self.key.size)
        with self.key.lock:
            self.key._value_buffer.seek(start)
            return self.key._value_buffer.read(max(0, stop - start))


@contextlib.contextmanager
def s3_server() -> Iterator[tuple[object, dict[str, str]]]:
    """Start moto's S3 server on a free loopback port.

    Yields
    ------
    fs : s3fs.S3FileSystem
        A file system on it.
    env : dict
        The environment a subprocess needs to reach it (credentials, ``AWS_ENDPOINT_URL``).
    """
    import fsspec
    from moto.server import ThreadedMotoServer

    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    srv = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    srv.start()
    host, port = srv.get_host_and_port()
    env = {
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
        "AWS_ENDPOINT_URL": f"http://{host}:{port}",
    }
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        fsspec.filesystem("s3").clear_instance_cache()
        yield fsspec.filesystem("s3", skip_instance_cache=True), dict(os.environ, **env)
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        srv.stop()


def put_file(path: str, bucket: str, key: str, *, piece: int = 1 << 26) -> None:
    """Put a local file into a bucket of the :func:`s3_server` running in this process, streamed into moto's
    buffer without HTTP (an upload of gigabytes through moto's server kept several copies in memory: 20 GB
    for a 2.9 GB file, and its multipart path lost parts); the bucket must exist.
    """
    import hashlib

    from moto.core import DEFAULT_ACCOUNT_ID
    from moto.s3.models import s3_backends

    md5 = hashlib.md5()
    with open(path, "rb") as f:
        while block := f.read(piece):
            md5.update(block)
    backend = s3_backends[DEFAULT_ACCOUNT_ID]["aws"]
    obj = backend.put_object(bucket, key, b"", etag=md5.hexdigest())
    with obj.lock, open(path, "rb") as f:
        while block := f.read(piece):
            obj._value_buffer.write(block)
        obj.contentsize = obj._value_buffer.tell()


@contextlib.contextmanager
def ranged_reads() -> Iterator[None]:
    """Within: moto serves an object's GET from its buffer by range (upload before, not within)."""
    from moto.s3.models import FakeKey

    value = FakeKey.value
    FakeKey.value = property(lambda self: _Ranges(self), value.fset)  # type: ignore[method-assign]
    try:
        yield
    finally:
        FakeKey.value = value  # type: ignore[method-assign]
