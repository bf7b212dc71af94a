"""A fake VAB environment container: the in-container side of the socket protocol
(`OGS/utils/server.py`, `MCS/agent/server.py`), driving any env with the VAB gym API.

Per turn it binds the port, accepts one connection, sends
`<text><IIMAGE>path</IIMAGE><RREWARD>r</RREWARD>` and reads the reply; at the end it sends
`<RREWARD>r</RREWARD><DDONE>reason</DDONE>` and waits for `okay`.
"""

from __future__ import annotations

import socket
import threading
from typing import Any


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FakeVABContainer(threading.Thread):
    def __init__(self, env: Any, episode_id: str, port: int, image: str = "/og_logs/000.png"):
        super().__init__(daemon=True)
        self.env = env
        self.episode_id = episode_id
        self.port = port
        self.image = image
        self.replies: list[str] = []
        self.acknowledged: str | None = None
        self.done: str | None = None
        self.error: BaseException | None = None
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", port))
        self._server.listen(1)

    def _turn(self, message: str) -> str:
        conn, _ = self._server.accept()
        with conn:
            conn.sendall(message.encode())
            return conn.recv(8192).decode()

    def run(self) -> None:
        try:
            obs, info = self.env.reset(options={"episode_id": self.episode_id})
            reward = float(info.get("reward", 0.0))
            while True:
                reply = self._turn(
                    f"{obs['text']}<IIMAGE>{self.image}</IIMAGE><RREWARD>{reward}</RREWARD>"
                )
                self.replies.append(reply)
                obs, reward, terminated, truncated, step_info = self.env.step(reply)
                reason = step_info.get("stop_reason")
                if terminated or truncated or reason:
                    self.done = str(reason or "task failed")
                    self.acknowledged = self._turn(
                        f"<RREWARD>{reward}</RREWARD><DDONE>{self.done}</DDONE>"
                    )
                    return
        except BaseException as exc:  # surfaced by the test
            self.error = exc
        finally:
            self._server.close()
