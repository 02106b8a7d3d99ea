"""`picking-cli view FILE.rrd`: open a recording in rerun's native viewer, or (``--web``) serve the web
viewer on 127.0.0.1 and print the address to open. Runs until the viewer is closed or Ctrl-C."""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

SERVE_TIMEOUT_S = 60.0  # how long --web waits for the viewer to answer before printing its address anyway


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE.rrd", help="a recording written by `picking-cli run`")
    p.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead of the native one")
    p.add_argument("--web-port", type=int, default=9090, help="HTTP port of the web viewer (default: 9090)")
    p.add_argument("--grpc-port", "--port", dest="grpc_port", type=int, default=9876,
                   help="gRPC port the recording is served on (default: 9876)")
    p.add_argument("--open", action="store_true",
                   help="with --web: also open the page in this machine's default browser")
    p.add_argument("--no-verify", action="store_true", help="skip `rerun rrd verify` before opening")


def web_viewer_url(web_port: int, grpc_port: int, host: str = "127.0.0.1") -> str:
    grpc = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(grpc, safe='')}"


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def port_in_use(port: int, host: str = "127.0.0.1") -> bool:
    """Whether ``port`` on ``host`` cannot be bound now (another server listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers bind: TIME_WAIT is no obstacle
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


def _wait_until_serving(process: subprocess.Popen, port: int, timeout: float, host: str = "127.0.0.1") -> bool:
    """True once ``port`` accepts connections; False if ``process`` exits first or ``timeout`` passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            return False
        try:
            with socket.create_connection((host, port), timeout=1.0):
                return True
        except OSError:
            time.sleep(0.2)
    return False


def main(args: argparse.Namespace) -> int:
    from picking.recording import rerun_executable, verify_recording

    path = Path(args.file)
    if not path.is_file():
        print(f"picking-cli view: {path}: no such file", file=sys.stderr)
        return 2
    if not args.no_verify:
        ok, message = verify_recording(path)
        if not ok:
            detail = " ".join(message.split())[-400:]  # one line: rerun's own words, shortened
            print(f"picking-cli view: {path} is not a valid rerun recording: {detail}", file=sys.stderr)
            return 2
    if args.web:
        for option, port in (("--web-port", args.web_port), ("--grpc-port", args.grpc_port)):
            if not 0 < port < 65536:
                print(f"picking-cli view: {option} {port} is not a TCP port (1-65535)", file=sys.stderr)
                return 2
            if port_in_use(port):
                print(f"picking-cli view: port {port} on 127.0.0.1 ({option}) is already in use; stop what "
                      f"serves there or pick another with {option}", file=sys.stderr)
                return 2
        if args.web_port == args.grpc_port:
            print(f"picking-cli view: --web-port and --grpc-port are both {args.web_port}; they must differ",
                  file=sys.stderr)
            return 2
    rerun = rerun_executable()
    if args.web:
        # --serve-web hosts the viewer without trying to start a browser here; --web-viewer also opens one.
        command = [rerun, "--web-viewer" if args.open else "--serve-web", "--bind", "127.0.0.1",
                   "--web-viewer-port", str(args.web_port), "--port", str(args.grpc_port), str(path)]
    else:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform.startswith("linux"):
            print(f"picking-cli view: no display here (DISPLAY and WAYLAND_DISPLAY are unset) for the native viewer; "
                  f"`picking-cli view {path} --web` serves it to a browser instead", file=sys.stderr)
            return 2
        command = [rerun, str(path)]
    # Stop the viewer on SIGTERM as on Ctrl-C.
    signal.signal(signal.SIGTERM, _interrupt)
    process = subprocess.Popen(command)
    try:
        if args.web:  # the address only once it answers: a viewer that failed to start is not "serving"
            if not _wait_until_serving(process, args.web_port, SERVE_TIMEOUT_S):
                code = process.poll()
                if code is not None:
                    print(f"picking-cli view: the web viewer exited (status {code}) before serving on "
                          f"127.0.0.1:{args.web_port}", file=sys.stderr)
                    return code or 1
                print(f"picking-cli view: the web viewer does not answer on 127.0.0.1:{args.web_port} yet",
                      file=sys.stderr)
            print(f"web viewer: {web_viewer_url(args.web_port, args.grpc_port)}", flush=True)
            print("(serving on 127.0.0.1 only; Ctrl-C to stop)", flush=True)
        return process.wait()
    except KeyboardInterrupt:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        return 0
