"""`/act` throughput of `agent-serve --policy random` on loopback.

    python benchmarks/bench_server.py [--seconds 10] [--connections 32] [--access-log]

Starts the server in its own process and loads it with `wrk` (Debian package `wrk`) when it is
installed, else with an httpx client (which then shares the CPU and understates the server).
Each request is a replanning call with a 5-step history, so the server renders the full
13 k-character EB-Habitat prompt, draws a plan, parses and validates it. Target: >= 500 req/s.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
BODY = {
    "env": "habitat",
    "instruction": "Move the apple to the sofa",
    "history": [{"action_id": 12, "feedback": "Last action executed successfully."}] * 5,
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(port: int, access_log: bool) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, str(ROOT / "server.py"), "--policy", "random", "--port", str(port)]
    if not access_log:
        cmd.append("--no-access-log")
    proc = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
    deadline = time.time() + 30
    while time.time() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("server did not start")


def with_wrk(url: str, seconds: int, connections: int) -> str:
    script = Path(tempfile.mkdtemp()) / "post.lua"
    body = json.dumps(BODY).replace("\\", "\\\\").replace('"', '\\"')
    script.write_text(
        f'wrk.method = "POST"\nwrk.body = "{body}"\nwrk.headers["Content-Type"] = "application/json"\n'
    )
    out = subprocess.run(
        [
            "wrk",
            "-t2",
            f"-c{connections}",
            f"-d{seconds}s",
            "-s",
            str(script),
            "--latency",
            url + "/act",
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return out


async def with_httpx(url: str, seconds: int, connections: int) -> str:
    done = 0
    errors = 0
    stop = time.perf_counter() + seconds
    async with httpx.AsyncClient(base_url=url, timeout=30) as client:

        async def worker() -> None:
            nonlocal done, errors
            while time.perf_counter() < stop:
                r = await client.post("/act", json=BODY)
                done += r.status_code == 200
                errors += r.status_code != 200

        start = time.perf_counter()
        await asyncio.gather(*(worker() for _ in range(connections)))
        wall = time.perf_counter() - start
    return f"httpx load: {done} ok, {errors} errors in {wall:.1f}s = {done / wall:.0f} req/s"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=int, default=10)
    ap.add_argument("--connections", type=int, default=32)
    ap.add_argument(
        "--access-log", action="store_true", help="keep the JSON access log on (to /dev/null)"
    )
    args = ap.parse_args()
    port = free_port()
    proc = start(port, args.access_log)
    url = f"http://127.0.0.1:{port}"
    try:
        check = httpx.post(url + "/act", json=BODY, timeout=10)
        assert check.status_code == 200 and check.json()["plan"], check.text
        if shutil.which("wrk"):
            print(with_wrk(url, args.seconds, args.connections))
        else:
            print(asyncio.run(with_httpx(url, args.seconds, args.connections)))
    finally:
        proc.kill()


if __name__ == "__main__":
    main()
