"""`picking-cli view FILE.rrd`: open a recording in rerun's native viewer, or (``--web``) serve the web
viewer on 127.0.0.1 and print the address to open. Runs until the viewer is closed or Ctrl-C."""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote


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


def main(args: argparse.Namespace) -> int:
    from picking.recording import rerun_executable, verify_recording

    path = Path(args.file)
    if not path.is_file():
        print(f"picking-cli view: {path}: no such file", file=sys.stderr)
        return 2
    if not args.no_verify:
        ok, message = verify_recording(path)
        if not ok:
            print(f"picking-cli view: {path} is not a valid rerun recording:\n{message}", file=sys.stderr)
            return 2
    rerun = rerun_executable()
    if args.web:
        # --serve-web hosts the viewer without trying to start a browser here; --web-viewer also opens one.
        command = [rerun, "--web-viewer" if args.open else "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(args.web_port),
                   "--port", str(args.grpc_port), str(path)]
    else:
        command = [rerun, str(path)]
    process = subprocess.Popen(command)
    if args.web:
        print(f"web viewer: {web_viewer_url(args.web_port, args.grpc_port)}", flush=True)
        print("(serving on 127.0.0.1 only; Ctrl-C to stop)", flush=True)
    # Stop the viewer on SIGTERM as on Ctrl-C.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return process.wait()
    except KeyboardInterrupt:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        return 0
