"""Shared helpers: configuration, side-by-side timing, rows and the machine description."""

from __future__ import annotations

import dataclasses
import datetime
import os
import platform
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np


@dataclasses.dataclass(frozen=True)
class Config:
    """Sizes and repetitions of one run (``smoke`` shrinks everything)."""

    smoke: bool = False
    reps: int = 7

    def size(self, full: int, smoke: int) -> int:
        return smoke if self.smoke else full


@dataclasses.dataclass
class Row:
    """One line of the table.

    ``ours`` and ``base`` are values in ``unit`` (``"s"``: seconds per call of ``n`` points,
    median of the repetitions; ``"B"``: bytes; ``"pts/s"``: throughput; ``"s compile"``).
    ``ratio`` is ``base / ours`` for ``kind="speedup"`` (higher is better) and ``ours / base``
    for ``kind="slowdown"`` (e.g. the distance to a roofline, lower is better).
    """

    topic: str
    name: str
    n: int
    ours: float
    base: float | None = None
    baseline: str = ""
    unit: str = "s"
    kind: str = "speedup"
    target: float | None = None
    note: str = ""
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def ratio(self) -> float | None:
        if self.base is None or not self.ours or not self.base:
            return None
        return self.base / self.ours if self.kind == "speedup" else self.ours / self.base

    @property
    def met(self) -> bool | None:
        r = self.ratio
        if self.target is None or r is None:
            return None
        return r >= self.target if self.kind == "speedup" else r <= self.target

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(ratio=self.ratio, met=self.met)
        return d


def block(x):
    """Wait for JAX results (a pytree); numpy results pass through."""
    return jax.block_until_ready(x)


def side_by_side(fns: dict[str, Callable[[], Any]], reps: int, warmup: int = 1) -> dict:
    """Run every function ``warmup`` times, then ``reps`` rounds in which each runs once, in
    turn (interleaved, so load drift hits all alike). Returns name -> list of seconds."""
    for fn in fns.values():
        for _ in range(warmup):
            block(fn())
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(reps):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            block(fn())
            times[name].append(time.perf_counter() - t0)
    return times


def median(xs) -> float:
    return float(statistics.median(xs))


def ratio_median(num: list[float], den: list[float]) -> float:
    """Median over repetitions of the per-round ratio num/den (robust to load spikes)."""
    return median([a / b for a, b in zip(num, den, strict=True)])


def fmt_time(seconds: float, n: int) -> str:
    per = seconds / n * 1e9
    per_s = f"{per:.3g} ns/pt" if per < 1e4 else f"{per / 1e3:.3g} µs/pt"
    return f"{seconds * 1e3:.3g} ms ({per_s})"


def fmt_value(value: float | None, unit: str, n: int) -> str:
    if value is None:
        return "—"
    if unit == "s":
        return fmt_time(value, n)
    if unit == "B":
        return f"{value / 2**20:.4g} MiB"
    if unit == "pts/s":
        return f"{value:.3g} pts/s"
    if unit == "s compile":
        return f"{value:.3g} s"
    return f"{value:.4g} {unit}"


class PeakRSS:
    """Context manager sampling this process's resident set size (Linux /proc) every ~2 ms;
    ``peak_delta`` is the peak minus the size at entry, in bytes (0 where unavailable)."""

    def __init__(self, interval: float = 0.002):
        self.interval = interval
        self.start = self.peak = 0
        self._stop = threading.Event()

    @staticmethod
    def rss() -> int:
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            return 0

    def _sample(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.rss())
            time.sleep(self.interval)

    def __enter__(self):
        self.start = self.peak = self.rss()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.rss())

    @property
    def peak_delta(self) -> int:
        return max(0, self.peak - self.start)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:  # noqa: BLE001  (not installed)
        return None


def loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def machine() -> dict:
    """CPU model, cores, versions, dtype, date and load average."""
    return {
        "cpu_model": _cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": _version("jax"),
        "jaxlib": _version("jaxlib"),
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "splines": _version("splines"),
        "devices": [str(d) for d in jax.devices()],
        "dtype": "float64 (float32 where a row says so)",
        "x64": bool(jax.config.jax_enable_x64),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "loadavg_start": loadavg(),
    }


def knot_times(rng, n: int) -> np.ndarray:
    """Strictly increasing knot times with gaps uniform in [0.5, 1.5], starting at 0."""
    return np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, n - 1))])
