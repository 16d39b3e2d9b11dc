"""Wake-up lateness of a periodic loop: a fixed-bin histogram, O(1) per cycle.

The realtime plant loop sleeps until each absolute deadline t_k = t_0 + k dt; the
lateness of cycle k is ``wake_k - t_k`` [ns] (>= 0 but for clock granularity), its
jitter. Storing every sample of a long run would grow memory; a histogram of
``bin_us`` wide bins up to ``range_us`` (one overflow bin beyond) keeps the p99 to one
bin's width and the maximum exactly, in constant memory.
"""

from __future__ import annotations


class LatenessHistogram:
    """Histogram of cycle lateness; :meth:`add` per cycle, quantiles on demand."""

    def __init__(self, bin_us: float = 10.0, range_us: float = 20_000.0) -> None:
        if not (bin_us > 0.0 and range_us >= bin_us):
            raise ValueError(
                f"LatenessHistogram: need 0 < bin_us <= range_us, got {bin_us}, {range_us}"
            )
        self._bin_ns = int(bin_us * 1000.0)
        self._n_bins = int(range_us // bin_us)
        self._counts = [0] * (self._n_bins + 1)  # the last bin: beyond range_us
        self.count = 0
        self.max_ns = 0

    def add(self, late_ns: int) -> None:
        """One cycle ``late_ns`` [ns] after its deadline (negative counts as 0)."""
        late_ns = max(int(late_ns), 0)
        self._counts[min(late_ns // self._bin_ns, self._n_bins)] += 1
        self.count += 1
        if late_ns > self.max_ns:
            self.max_ns = late_ns

    def quantile_us(self, q: float) -> float:
        """Upper edge of the bin holding the ``q`` quantile [us] (0 when empty); the
        overflow bin reports the maximum."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"quantile must be in [0, 1], got {q}")
        if self.count == 0:
            return 0.0
        rank = q * self.count
        seen = 0
        for i, c in enumerate(self._counts):
            seen += c
            if seen >= rank and c:
                if i == self._n_bins:
                    return self.max_ns * 1e-3
                return min((i + 1) * self._bin_ns, self.max_ns) * 1e-3
        return self.max_ns * 1e-3

    @property
    def max_us(self) -> float:
        return self.max_ns * 1e-3
