"""A rerun viewer as ``ftcontrol run --connect`` meets it: checked before the run
(:func:`ftcontrol.writers.viewer.check_viewer`), and a stream bounded by ``--viewer-timeout``
whatever the peer does (:class:`ftcontrol.writers.run_folder.ViewerStream`).

The peers are real: rerun's own gRPC server (``rerun.serve_grpc``, in a subprocess), a port
where nothing listens, a listener that accepts and never answers, one that answers as HTTP/1,
and one that answers HTTP/2's preface as a server does and then stops reading (the hang that
rerun's flush timeout alone does not bound)."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rerun as rr

from ftcontrol.result import SimResult
from ftcontrol.writers.viewer import ViewerUnreachable, check_viewer

ROOT = Path(__file__).parents[1]
SHORT = (
    f'extends = "{(ROOT / "scenarios" / "planar_2dof_nominal.toml").as_posix()}"\nduration = 0.2\n'
)
#: The server side of HTTP/2's preface: an empty SETTINGS frame (RFC 9113 §6.5).
SETTINGS = bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def peer() -> Iterator[Callable[[Callable[[socket.socket], None]], int]]:
    """Start a listener on a free port whose connections ``handle`` serves (in a thread)."""
    socks: list[socket.socket] = []
    stop = threading.Event()

    def start(handle: Callable[[socket.socket], None]) -> int:
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        srv.settimeout(0.2)
        socks.append(srv)

        def serve() -> None:
            while not stop.is_set():
                try:
                    conn, _ = srv.accept()
                except (TimeoutError, OSError):
                    continue
                socks.append(conn)
                threading.Thread(target=handle, args=(conn,), daemon=True).start()

        threading.Thread(target=serve, daemon=True).start()
        return srv.getsockname()[1]

    yield start
    stop.set()
    for s in socks:
        s.close()


def _silent(conn: socket.socket) -> None:
    time.sleep(60)


def _http1(conn: socket.socket) -> None:
    conn.recv(1024)
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")


def _stalls_after_settings(conn: socket.socket) -> None:
    conn.recv(24 + 9)  # the client's preface and SETTINGS
    conn.sendall(SETTINGS)
    time.sleep(60)  # then never reads again, never acknowledges


@pytest.fixture(scope="module")
def rerun_server() -> Iterator[int]:
    """rerun's own gRPC server (what a viewer listens with), in a subprocess."""
    port = _free_port()
    code = (
        "import sys, time, rerun as rr\n"
        "rr.init('ftcontrol-test-server')\n"
        f"print(rr.serve_grpc(grpc_port={port}), flush=True)\n"
        "time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # the server's URL once it listens
        assert f":{port}" in line, proc.stderr.read() if proc.stderr else line
        yield port
    finally:
        proc.kill()
        proc.wait(5)


def _run(tmp_path: Path, *args: str, limit: float) -> subprocess.CompletedProcess[str]:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SHORT)
    return subprocess.run(
        [sys.executable, "-m", "ftcontrol.cli", "run", str(scenario), "--no-figures", *args],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
        timeout=limit,
    )


def test_rerun_s_own_server_passes_the_check(rerun_server: int) -> None:
    assert check_viewer(f"127.0.0.1:{rerun_server}", 5.0) == (
        f"rerun+http://127.0.0.1:{rerun_server}/proxy"
    )


@pytest.mark.parametrize(
    ("handle", "says"),
    [
        (None, "nothing listens"),
        (_silent, "did not answer within 1 s"),
        (_http1, "not as a gRPC"),
    ],
    ids=["nobody", "silent", "http1"],
)
def test_a_peer_that_is_no_viewer_is_found_within_the_timeout(
    peer: Callable[[Callable[[socket.socket], None]], int],
    handle: Callable[[socket.socket], None] | None,
    says: str,
) -> None:
    port = _free_port() if handle is None else peer(handle)
    t0 = time.monotonic()
    with pytest.raises(ViewerUnreachable, match=says):
        check_viewer(f"127.0.0.1:{port}", 1.0)
    assert time.monotonic() - t0 < 2.0


def test_run_streams_to_rerun_s_server(tmp_path: Path, rerun_server: int) -> None:
    res = _run(tmp_path, "--out", "out", "--connect", f"127.0.0.1:{rerun_server}", limit=120)
    assert res.returncode == 0, res.stderr
    assert "the stream to the rerun viewer" in res.stderr  # its progress line
    assert "could not write" not in res.stderr


def test_a_viewer_that_stops_answering_is_given_up_at_the_timeout(
    tmp_path: Path, peer: Callable[[Callable[[socket.socket], None]], int]
) -> None:
    """It passes the check before the run, then takes nothing: the run ends with exit 1
    after ``--viewer-timeout`` (and rerun's disconnect), the file whole all the same."""
    port = peer(_stalls_after_settings)
    t0 = time.monotonic()
    assert _run(tmp_path, "--out", "plain", "--no-rerun", limit=600).returncode == 0
    plain = time.monotonic() - t0  # the same run with no viewer (a recompile included)
    t0 = time.monotonic()
    res = _run(
        tmp_path,
        "--out",
        "out",
        "--connect",
        f"127.0.0.1:{port}",
        "--viewer-timeout",
        "2",
        limit=120,
    )
    elapsed = time.monotonic() - t0
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert "could not write the stream to the rerun viewer" in res.stderr
    assert "waiting for the rerun viewer to take the data (at most" in res.stderr  # progress
    # the run, then at most 2 s + 5 s of rerun's disconnect (and 5 s for the file and the
    # machine's noise), not a hang
    assert elapsed - plain < 12, (elapsed, plain)
    rows = 0
    for chunk in rr.chunk.RrdReader(str(tmp_path / "out" / "recording.rrd")).stream():
        if chunk.entity_path == "/joints/joint1/q" and "sim_time" in chunk.timeline_names:
            rows += chunk.num_rows
    assert rows == len(SimResult.load(tmp_path / "out" / "result.npz").t)  # every row
