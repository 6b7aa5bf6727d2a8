"""Where a recording goes: a .rrd file, a spawned native viewer, or the web viewer served on localhost."""

import os
import shutil
import socket
import sys
from pathlib import Path
from urllib.parse import quote

import rerun as rr

DEFAULT_WEB_PORT, DEFAULT_GRPC_PORT = 9090, 9876


def has_display() -> bool:
    """Whether a native window can open (X11 or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_executable() -> str | None:
    """The `rerun` viewer binary: on PATH, else next to this interpreter (an un-activated venv)."""
    found = shutil.which("rerun")
    sibling = Path(sys.executable).with_name("rerun")
    return found or (str(sibling) if sibling.is_file() else None)


def web_viewer_url(grpc_uri: str, web_port: int) -> str:
    """The localhost URL of the served web viewer, pointed at the gRPC stream."""
    return f"http://localhost:{web_port}/?url={quote(grpc_uri, safe='')}"


def port_open(port: int, host: str = "127.0.0.1") -> bool:
    """Whether something listens on `host:port`."""
    with socket.socket() as sock:
        sock.settimeout(0.5)
        return sock.connect_ex((host, port)) == 0


def spawn_native(port: int) -> bool:
    """Starts a native viewer listening on `port`; False when it did not come up (no binary, no usable display)."""
    try:
        rr.spawn(port=port, connect=False, executable_path=rerun_executable())
    except Exception:  # noqa: BLE001 - any failure to start means: fall back to the web viewer
        return False
    return port_open(port)


def open_sink(rec: rr.RecordingStream, save: str | Path | None, web: bool = False,
              web_port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT) -> str:  # fmt: skip
    """Connects `rec` to its sink and returns a one-line description of where the data goes.

    `save` writes a file; otherwise a native viewer is spawned when a display exists (and `web` is off),
    else a gRPC server and the web viewer are served on localhost (the URL is in the description).
    """
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        rec.save(save)
        return f"writing {save}"
    if has_display() and not web:
        if spawn_native(grpc_port):
            rec.connect_grpc(f"rerun+http://127.0.0.1:{grpc_port}/proxy")
            return f"streaming to a native rerun viewer (port {grpc_port})"
        print("could not start the native rerun viewer; serving the web viewer instead", file=sys.stderr)
    uri = rec.serve_grpc(grpc_port=grpc_port)
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=uri)
    return f"web viewer: {web_viewer_url(uri, web_port)}"
