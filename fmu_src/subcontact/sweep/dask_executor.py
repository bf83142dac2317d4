"""The Dask executor of a sweep (``--dask ADDRESS`` or ``--dask local:N``; optional extra
``subcontact[dask]``): the address checked and the scheduler probed before anything is written, the
FMUs scattered to every worker as bytes (:mod:`subcontact.sweep.shipping`), one task per row."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .rows import run_task
from .shipping import blobs_key, builtin_fmus, holds_fmus, user_fmus
from .spec import SweepError

__all__ = ["DASK_TIMEOUT_S", "DASK_DEFAULT_PORT", "check_dask_address", "probe_scheduler", "connect_dask",
           "run_dask"]

#: seconds for each of: the TCP connection to a Dask scheduler, its handshake, the client's registration
DASK_TIMEOUT_S = 10.0
DASK_DEFAULT_PORT = 8786
HANDSHAKE_MAX = 1 << 20      # bytes: a scheduler's handshake is a few hundred


def check_dask_address(address: str) -> tuple[str, int] | None:
    """Check the form of ``--dask``: ``local:N``, ``tcp://HOST[:PORT]`` or ``HOST[:PORT]`` (port 8786 by
    default). Returns (host, port) of a scheduler address, None for ``local:N``; SweepError otherwise."""
    shown = repr(address) if not address.strip() else address
    if not isinstance(address, str) or not address.strip():
        raise SweepError(f"--dask {shown}: give a scheduler address (tcp://HOST:PORT) or local:N")
    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise SweepError(f"--dask {address}: expected local:N with N >= 1 worker processes")
        return None
    rest = address
    port: str | None
    if "://" in address:
        scheme, rest = address.split("://", 1)
        if scheme != "tcp":
            hint = " (tls:// needs certificates, which --dask does not take)" if scheme == "tls" else ""
            raise SweepError(f"--dask {address}: the {scheme}:// protocol is not supported{hint}; give "
                             f"tcp://HOST:PORT or local:N")
    if rest.startswith("["):                         # [IPv6]:port
        host, _, port = rest[1:].partition("]")
        port = port[1:] if port.startswith(":") else (None if not port else "bad")
    else:
        host, sep, port = rest.rpartition(":")
        if not sep:
            host, port = rest, None
    if not host or "/" in host or any(c.isspace() for c in host):
        raise SweepError(f"--dask {address}: expected tcp://HOST:PORT, local:N or HOST:PORT")
    if port is None:
        return host, DASK_DEFAULT_PORT
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepError(f"--dask {address}: port {port!r} is not a number in 1..65535")
    return host, int(port)


def probe_scheduler(address: str, host: str, port: int) -> None:
    """Connect to ``host:port`` and read the handshake that a Dask scheduler sends on every new
    connection (distributed's TCP framing: an 8-byte length, then the frames), each within
    DASK_TIMEOUT_S: a port that accepts and never answers, or answers something else (an HTTP server,
    garbage), is a SweepError here instead of a hang or distributed's traceback."""
    import socket
    import struct

    def fail(why):
        return SweepError(f"--dask {address}: {why}")
    try:
        from distributed.protocol import loads
        from distributed.protocol.utils import unpack_frames
    except ImportError:
        raise SweepError("--dask needs the optional extra: pip install 'subcontact[dask]'") from None

    deadline = time.monotonic() + DASK_TIMEOUT_S
    try:
        sock = socket.create_connection((host, port), timeout=DASK_TIMEOUT_S)
    except TimeoutError:
        raise fail(f"cannot connect to the Dask scheduler: no connection within {DASK_TIMEOUT_S:g} s") from None
    except OSError as exc:
        raise fail(f"cannot connect to the Dask scheduler: {exc.strerror or exc}") from None
    try:
        def read(n):
            buf = b""
            while len(buf) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError
                sock.settimeout(left)
                chunk = sock.recv(n - len(buf))
                if not chunk:
                    raise fail("not a Dask scheduler: it closed the connection without a handshake"
                               + (f" (after {buf[:40]!r})" if buf else ""))
                buf += chunk
            return buf
        try:
            head = read(8)
            (n,) = struct.unpack("Q", head)
            if not 16 <= n <= HANDSHAKE_MAX:
                raise fail(f"not a Dask scheduler: it answered {head!r}, not a Dask handshake")
            body = read(n)
        except TimeoutError:
            raise fail(f"not a Dask scheduler: it accepted the connection but sent no handshake within "
                       f"{DASK_TIMEOUT_S:g} s") from None
        except OSError as exc:
            raise fail(f"cannot read from it: {exc.strerror or exc}") from None
        try:
            frames, missing = unpack_frames(body, partial=True)
            msg = loads(frames) if not missing else None
        except Exception:  # noqa: BLE001 - the protocol raises many types for bytes that are not its own
            msg = None
        if not (isinstance(msg, dict) and "pickle-protocol" in msg):
            raise fail(f"not a Dask scheduler: its reply {head + body[:24]!r}... is not a Dask handshake")
    finally:
        sock.close()


def connect_dask(address: str, client_class):
    """A distributed Client of the scheduler at ``address`` (checked and probed first), or SweepError."""
    got = check_dask_address(address)
    if got is None:
        raise SweepError(f"--dask {address}: local:N starts a cluster of its own, there is no scheduler to connect to")
    host, port = got
    probe_scheduler(address, host, port)
    url = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"
    try:
        return client_class(url, timeout=f"{DASK_TIMEOUT_S}s")
    except Exception as exc:  # noqa: BLE001 - distributed raises OSError, TimeoutError, AssertionError, ...
        why = " ".join(str(exc).split())[:300] or type(exc).__name__
        raise SweepError(f"--dask {address}: cannot connect to the Dask scheduler: {why}") from None


def run_dask(tasks, fmu_dir: Path, address: str):
    """Yield rows from a Dask cluster: ``local:N`` starts a LocalCluster of N worker processes (one
    thread each), anything else is a scheduler address. The FMUs are scattered to every worker as bytes."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SweepError("--dask needs the optional extra: pip install 'subcontact[dask]'") from None
    cluster = None
    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise SweepError(f"--dask {address}: expected local:N with N >= 1 worker processes")
        cluster = LocalCluster(n_workers=int(n), threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = connect_dask(address, Client)
    try:
        # our FMUs and the users' FMUs of the systems go to every worker as bytes (a remote worker has
        # neither the client's build directory nor its files)
        # only the FMUs the swept systems use; hashed once here, not by a worker for every task (~0.1 s
        # per task for seven 6 MB FMUs, as long as a 0.5 s run at the compiled loop's speed); not sent at
        # all when every worker already holds them from an earlier sweep (broadcasting 42 MB took 0.7 s
        # per sweep on a LocalCluster of 2)
        blobs: dict[str, Any]
        try:
            blobs = {"builtin": {p.name: p.read_bytes() for p in sorted(Path(fmu_dir).glob("*.fmu"))
                                 if p.stem in builtin_fmus(tasks)},
                     "user": {f: Path(f).read_bytes() for f in user_fmus(tasks)}}
        except OSError as exc:
            raise SweepError(f"cannot read an FMU to send to the Dask workers: {exc}") from None
        blobs["key"] = blobs_key(blobs)
        held = client.run(holds_fmus, blobs["key"])
        if held and all(held.values()):
            blobs = {"key": blobs["key"]}
        [fut_blobs] = client.scatter([blobs], broadcast=True)
        futures = [client.submit(run_task, t, None, fut_blobs, pure=False) for t in tasks]
        try:
            for f in as_completed(futures):
                yield f.result()
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


