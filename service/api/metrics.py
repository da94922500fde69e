"""Prometheus metrics of one server: counted on the hot path with plain ints, read at scrape time."""

import threading
from dataclasses import dataclass, field

from prometheus_client import CollectorRegistry, start_http_server
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily

__all__ = ["ServiceMetrics"]

# Per-message estimate latency buckets [s]: a 1 kHz robot needs well under a millisecond per sample.
LATENCY_BUCKETS = (0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, float("inf"))


@dataclass
class ServiceMetrics:
    """Counters the servicer bumps; a collector turns them (and the core's own counts) into metrics."""

    samples_in: int = 0
    messages_in: int = 0
    bad_messages: int = 0
    latency_counts: list[int] = field(default_factory=lambda: [0] * len(LATENCY_BUCKETS))
    latency_sum: float = 0.0
    feed_cpu_seconds: float = 0.0
    """CPU time of the threads that fed the messages, while feeding them (the chain, its checks and
    replies; a session worker's own CPU is not in it)."""
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def observe_message(self, samples: int, seconds: float, cpu_seconds: float = 0.0) -> None:
        """One message fed: its samples, the wall time it took and the feeding thread's CPU time [s]."""
        with self._lock:
            self.samples_in += samples
            self.messages_in += 1
            self.latency_sum += seconds
            self.feed_cpu_seconds += cpu_seconds
            for i, bound in enumerate(LATENCY_BUCKETS):
                if seconds <= bound:
                    self.latency_counts[i] += 1
                    break

    def observe_bad_message(self) -> None:
        with self._lock:
            self.bad_messages += 1

    def registry(self, core_provider) -> CollectorRegistry:
        """A registry holding this server's metrics; ``core_provider()`` is the core or None (loading)."""
        registry = CollectorRegistry()
        registry.register(_Collector(self, core_provider))
        return registry

    def serve_http(self, address: str, port: int, core_provider) -> None:
        """Serves /metrics on ``address:port`` (a daemon thread)."""
        start_http_server(port, addr=address, registry=self.registry(core_provider))


class _Collector:
    def __init__(self, metrics: ServiceMetrics, core_provider) -> None:
        self._metrics = metrics
        self._core = core_provider

    def collect(self):
        m = self._metrics
        with m._lock:
            samples, messages, bad = m.samples_in, m.messages_in, m.bad_messages
            counts, total, feed_cpu = list(m.latency_counts), m.latency_sum, m.feed_cpu_seconds
        yield CounterMetricFamily("digitact_samples", "Robot samples received", value=samples)
        yield CounterMetricFamily(
            "digitact_feed_cpu_seconds", "CPU time spent feeding messages to their sessions", value=feed_cpu
        )
        yield CounterMetricFamily("digitact_state_messages", "RobotState messages received", value=messages)
        yield CounterMetricFamily("digitact_bad_messages", "Messages refused as invalid", value=bad)
        cumulative, buckets = 0, []
        for bound, count in zip(LATENCY_BUCKETS, counts, strict=True):
            cumulative += count
            buckets.append(("+Inf" if bound == float("inf") else repr(bound), cumulative))
        yield HistogramMetricFamily(
            "digitact_estimate_seconds", "Time to process one RobotState message", buckets=buckets, sum_value=total
        )
        core = self._core()
        if core is None:
            return
        hub = core.hub
        events = CounterMetricFamily("digitact_events_published", "Events published", labels=["kind"])
        for kind, count in hub.published_by_kind.items():
            events.add_metric([kind], count)
        yield events
        yield CounterMetricFamily(
            "digitact_events_dropped", "Events dropped for slow subscribers", value=hub.dropped_total
        )
        yield GaugeMetricFamily(
            "digitact_robots_connected", "Robot state streams open", value=len(core.connected_robots())
        )
        yield GaugeMetricFamily("digitact_subscribers", "Event subscriptions open", value=hub.num_subscribers)
