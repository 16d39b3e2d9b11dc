"""The distributed engine of the sweeps: Dask distributed, local or on a cluster.

:func:`run_samples` maps a task (default :func:`~jem_bringup.sweep.sample.run_sample`)
over sample descriptions on a Dask cluster and returns one row per sample, in order.
:func:`sweep` does the same into a folder, resumably: each finished row is appended to
``rows.jsonl`` as it arrives, a rerun skips the ids found there, and ``table.parquet``
is written from all rows at the end.

Failure model: a task that raises or a run that diverges is a row (the task records it);
a worker process that dies (killed, segfault, out of memory) is restarted by its nanny and
its task rescheduled, up to :data:`ALLOWED_FAILURES` times; a task that kills every worker
it lands on becomes a row with ``outcome = "crashed"``. Nothing of this ends the sweep.

Dask charges a dead worker to every task assigned to it, not only to the one that killed
it, so a sample that kills its workers can use up the allowed failures of a bystander
queued beside it. A sample given up that way (``KilledWorker``) is therefore run again
alone on the cluster, once the others are done: there, only its own crashes count, and
``crashed`` means that the sample itself kills its workers.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from jem_bringup.sweep.sample import run_sample

ROWS_FILE = "rows.jsonl"
TABLE_FILE = "table.parquet"
SAMPLES_FILE = "samples.json"
# Workers a task may take down before it is given up (dask's distributed.scheduler.
# allowed-failures): a worker killed once by a transient cause is retried.
ALLOWED_FAILURES = 3
CONNECT_TIMEOUT_S = 20.0  # to reach a scheduler given by address

Row = dict[str, Any]
Task = Callable[[Mapping[str, Any]], Row]


class EngineError(RuntimeError):
    """The engine could not start or reach its cluster (one line)."""


def default_workers() -> int:
    """As many workers as cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _client(address: str | None, workers: int | None) -> Any:
    """A dask Client: of a new local cluster (one single-threaded process per worker), or
    attached to the scheduler at ``address``."""
    import dask
    from distributed import Client, LocalCluster

    dask.config.set(
        {
            "distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
            # A run is a few seconds of C++ that holds the GIL between chunks: no false alarms.
            "distributed.admin.tick.limit": "30s",
        }
    )
    try:
        if address:
            return Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
        n = workers or default_workers()
        # One thread per worker (the runs are CPU-bound); BLAS single-threaded in the workers.
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: never collides with another cluster
            silence_logs=logging.ERROR,
            memory_limit=0,  # no automatic pause or kill: a run's memory is a few MB
        )
        return Client(cluster)
    except (OSError, TimeoutError) as exc:
        where = f"the scheduler at {address}" if address else "a local cluster"
        raise EngineError(f"cannot reach {where}: {exc}") from None


def _crashed_row(sample: Mapping[str, Any], exc: BaseException) -> Row:
    text = str(exc).splitlines()[0] if str(exc) else ""
    row: Row = {
        "id": str(sample.get("id", "")),
        "outcome": "crashed",
        "completed": False,
        "reason": f"{type(exc).__name__}: {text}",
        "bag": "",
    }
    for name, value in (sample.get("values") or {}).items():
        row[f"x.{name}"] = value
    return row


def _run_on(
    client: Any,
    task: Task,
    samples: Sequence[Mapping[str, Any]],
    indices: Iterable[int],
    tag: str,
    finish: Callable[[int, Row], None],
    *,
    rerun: bool = True,
) -> list[int]:
    """Run ``samples[i]`` for ``i`` in ``indices`` on ``client``, calling ``finish(i, row)``
    as each row arrives. With ``rerun``, a sample given up because its workers died is not
    finished but returned (in order), to be run again alone."""
    from distributed import KilledWorker, as_completed

    futures = {
        client.submit(task, dict(samples[i]), key=f"jem-sample-{tag}-{i}", pure=False): i
        for i in indices
    }
    killed = []
    for future in as_completed(futures):
        i = futures[future]
        try:
            row = future.result()
        except KilledWorker as exc:
            if rerun:
                killed.append(i)
                future.release()
                continue
            row = _crashed_row(samples[i], exc)
        except Exception as exc:  # a task that raised
            row = _crashed_row(samples[i], exc)
        finish(i, row)
        future.release()
    return sorted(killed)


def run_samples(
    samples: Sequence[Mapping[str, Any]],
    *,
    task: Task = run_sample,
    address: str | None = None,
    workers: int | None = None,
    on_row: Callable[[Row], None] | None = None,
) -> list[Row]:
    """``task(sample)`` for every sample on the engine; the rows in the order of ``samples``.

    ``address``: a running Dask scheduler (``tcp://host:8786``); default a local cluster of
    ``workers`` processes (default :func:`default_workers`), closed at the end.
    ``on_row(row)`` is called in this process as each row arrives (progress, checkpoints).
    ``task`` must be importable by the workers (a module-level function) and should record
    its own failures in its row, as ``run_sample`` does; one that raises, or kills every
    worker it runs on, gives a row with ``outcome = "crashed"``; a sample given up by Dask
    because its workers died is run once more alone before it is called crashed.

    Raises:
        EngineError: the cluster cannot be started or reached.
        ValueError: two samples share an id.
    """
    ids = [str(s.get("id", "")) for s in samples]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise ValueError(f"samples: id {dup!r} appears more than once")
    if not samples:
        return []
    client = _client(address, workers)
    rows: dict[int, Row] = {}

    def finish(i: int, row: Row) -> None:
        rows[i] = row
        if on_row is not None:
            on_row(row)

    try:
        stamp = time.time_ns()  # keys unique per call: a cluster may hold an earlier run's
        killed = _run_on(client, task, samples, range(len(samples)), f"{stamp}", finish)
        for i in killed:  # alone on the cluster: only its own crashes count now
            _run_on(client, task, samples, [i], f"{stamp}-alone", finish, rerun=False)
    finally:
        cluster = getattr(client, "cluster", None)
        client.close()
        if cluster is not None and not address:
            cluster.close()
    return [rows[i] for i in range(len(samples))]


# -- a sweep into a folder --------------------------------------------------------------------


def read_jsonl(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines log, in order; a line torn by a kill is skipped
    (its sample or evaluation runs again). No file: no records."""
    p = Path(path)
    if not p.is_file():
        return []
    records = []
    for line in p.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict):
            records.append(rec)
    return records


def read_rows(out_dir: str | os.PathLike[str]) -> dict[str, Row]:
    """The finished rows of ``out_dir/rows.jsonl`` by id (a torn last line is ignored)."""
    return {str(r["id"]): r for r in read_jsonl(Path(out_dir) / ROWS_FILE) if "id" in r}


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN), nested too."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    return value


class Progress:
    """Progress on stderr: a tqdm bar of samples on a terminal; otherwise one line per
    finished sample (count, outcome, rate and time left), readable in a log."""

    def __init__(self, total: int, done: int, enabled: bool = True) -> None:
        self.total, self.done, self.enabled = total, done, enabled
        self.new = 0
        self.t0 = time.monotonic()
        self.tty = sys.stderr.isatty()
        self._bar: Any = None

    def __call__(self, row: Row) -> None:
        self.done += 1
        self.new += 1
        if not self.enabled:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=self.total, initial=self.done - 1, unit="run", desc="jem_sweep",
                    file=sys.stderr,
                )  # fmt: skip
            self._bar.set_postfix_str(f"{row['id']} {row.get('outcome')}", refresh=False)
            self._bar.update(1)
            return
        elapsed = time.monotonic() - self.t0
        rate = self.new / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        eta = f"{left / 60:.1f} min left" if math.isfinite(left) else "time left unknown"
        wall = row.get("wall_s")
        wall_text = f" {wall:.1f} s" if isinstance(wall, float) else ""
        print(
            f"jem_sweep: [{self.done}/{self.total}] {row['id']} {row.get('outcome')}{wall_text}"
            f" | {rate * 60:.1f} samples/min, {eta}",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def sweep(
    samples: Sequence[Mapping[str, Any]],
    out_dir: str | os.PathLike[str],
    *,
    task: Task = run_sample,
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> list[Row]:
    """:func:`run_samples` into ``out_dir``, skipping the samples already in its rows.

    Writes ``samples.json`` (the descriptions), appends ``rows.jsonl`` as rows arrive, and
    writes ``table.parquet`` with one row per sample, in the order of ``samples``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / SAMPLES_FILE).write_text(json.dumps([dict(s) for s in samples], indent=1) + "\n")
    done = read_rows(out)
    wanted = {str(s["id"]) for s in samples}
    done = {k: v for k, v in done.items() if k in wanted}
    todo = [s for s in samples if str(s["id"]) not in done]
    bar = Progress(len(samples), len(done), progress)
    if progress:
        print(
            f"jem_sweep: {len(samples)} samples, {len(done)} already done, {len(todo)} to run",
            file=sys.stderr,
            flush=True,
        )
    rows_path = out / ROWS_FILE
    torn = rows_path.is_file() and not rows_path.read_bytes().endswith(b"\n")
    with rows_path.open("a") as rows_file:
        if torn and rows_path.stat().st_size:
            rows_file.write("\n")  # end a line cut by a kill: the next row starts clean

        def record(row: Row) -> None:
            rows_file.write(json.dumps(json_safe(row)) + "\n")
            rows_file.flush()  # a killed sweep keeps every finished row
            done[str(row["id"])] = row
            bar(row)

        try:
            run_samples(todo, task=task, address=address, workers=workers, on_row=record)
        finally:
            bar.close()
    rows = [done[str(s["id"])] for s in samples]
    write_table(rows, out / TABLE_FILE)
    return rows


def write_table(rows: Iterable[Row], path: str | os.PathLike[str]) -> Path:
    """Rows as one Parquet table (columns: the union of the rows' keys, missing = null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [json_safe(r) for r in rows]
    names: list[str] = []
    for r in rows:
        names.extend(k for k in r if k not in names)
    columns = {n: [r.get(n) for r in rows] for n in names}
    table = pa.table({n: pa.array(v) for n, v in columns.items()})
    p = Path(path)
    pq.write_table(table, p)
    return p


def read_table(path: str | os.PathLike[str]) -> list[Row]:
    """The rows of a table written by :func:`write_table`."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
