"""Process metrics in the Prometheus text exposition format (no client library needed)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

LATENCY_BUCKETS = (0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0)
Labels = tuple[tuple[str, str], ...]


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _fmt_labels(labels: Labels, extra: Labels = ()) -> str:
    items = (*labels, *extra)
    if not items:
        return ""
    return "{" + ",".join(f'{k}="{_escape(v)}"' for k, v in items) + "}"


class Counter:
    def __init__(self, name: str, help_text: str) -> None:
        self.name, self.help = name, help_text
        self._values: dict[Labels, float] = {}
        self._lock = threading.Lock()

    def inc(self, amount: float = 1.0, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            self._values[key] = self._values.get(key, 0.0) + amount

    def value(self, **labels: str) -> float:
        return self._values.get(tuple(sorted(labels.items())), 0.0)

    def render(self) -> list[str]:
        lines = [f"# HELP {self.name} {self.help}", f"# TYPE {self.name} counter"]
        lines += [f"{self.name}{_fmt_labels(k)} {v:g}" for k, v in sorted(self._values.items())]
        return lines


class Histogram:
    def __init__(
        self, name: str, help_text: str, buckets: Sequence[float] = LATENCY_BUCKETS
    ) -> None:
        self.name, self.help, self.buckets = name, help_text, tuple(buckets)
        self._series: dict[Labels, list[float]] = {}  # bucket counts..., sum, count
        self._lock = threading.Lock()

    def observe(self, value: float, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            series = self._series.setdefault(key, [0.0] * (len(self.buckets) + 2))
            for i, bound in enumerate(self.buckets):
                if value <= bound:
                    series[i] += 1
            series[-2] += value
            series[-1] += 1

    def render(self) -> list[str]:
        lines = [f"# HELP {self.name} {self.help}", f"# TYPE {self.name} histogram"]
        for key, series in sorted(self._series.items()):
            for bound, count in zip(self.buckets, series, strict=False):
                lines.append(
                    f"{self.name}_bucket{_fmt_labels(key, (('le', f'{bound:g}'),))} {count:g}"
                )
            lines.append(f"{self.name}_bucket{_fmt_labels(key, (('le', '+Inf'),))} {series[-1]:g}")
            lines.append(f"{self.name}_sum{_fmt_labels(key)} {series[-2]:g}")
            lines.append(f"{self.name}_count{_fmt_labels(key)} {series[-1]:g}")
        return lines


class Gauge:
    def __init__(self, name: str, help_text: str, read: Callable[[], float]) -> None:
        self.name, self.help, self.read = name, help_text, read

    def render(self) -> list[str]:
        return [
            f"# HELP {self.name} {self.help}",
            f"# TYPE {self.name} gauge",
            f"{self.name} {self.read():g}",
        ]


class ServerMetrics:
    """What the policy server exports on /metrics."""

    def __init__(self, active_sessions: Callable[[], float]) -> None:
        p = "agent_runtime_"
        self.requests = Counter(p + "http_requests_total", "HTTP requests by route and status.")
        self.latency = Histogram(
            p + "http_request_duration_seconds", "HTTP request latency by route."
        )
        self.model_seconds = Counter(p + "model_seconds_total", "Time spent waiting for the model.")
        self.runtime_seconds = Counter(
            p + "runtime_seconds_total", "Prompt rendering and parsing time."
        )
        self.tokens = Counter(p + "tokens_total", "Tokens reported by the backend, by kind.")
        self.decisions = Counter(p + "decisions_total", "Model decisions by outcome.")
        self.parse_errors = Counter(p + "parse_errors_total", "Unusable model outputs by kind.")
        self.repairs = Counter(
            p + "parse_repairs_total", "Repairs applied to model outputs, by repair."
        )
        self.sessions = Gauge(p + "active_sessions", "Open sessions.", active_sessions)

    def render(self) -> str:
        parts: list[Counter | Histogram | Gauge] = [
            self.requests,
            self.latency,
            self.model_seconds,
            self.runtime_seconds,
            self.tokens,
            self.decisions,
            self.parse_errors,
            self.repairs,
            self.sessions,
        ]
        return "\n".join(line for m in parts for line in m.render()) + "\n"
