"""``jem_sweep report``: figures and tables of sweep folders.

Groups are ``scenario (law)``; the varied quantities are the scalar ``x.<target>``
columns (an error's size when the spec draws it with ``sign: random``). Writes into the
report folder:

- ``success_rate.png``: fraction of completed runs per group against each varied
  quantity, in equal-width bins;
- ``distributions.png``: max deflection (j1-j3) and max end-effector position error of
  the completed runs, per group (log scale);
- ``error_vs_size.png``: max end-effector position error and max deflection of every
  completed run against each varied quantity, per group: how the tracking degrades;
- ``parameter_space.png``: the samples in the plane of each pair of varied quantities,
  coloured by outcome, one row per group: where each law fails;
- ``report.md``: outcome counts, percentiles and the success rate per bin.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

BINS = 5
OUTCOME_COLOURS = {
    "completed": "tab:green",
    "diverged": "tab:red",
    "failed": "tab:orange",
    "error": "black",
    "crashed": "tab:purple",
}


class ReportError(ValueError):
    """No table to report on (one line)."""


def load_rows(dirs: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """Rows of the sweep folders: their ``table.parquet``, else their ``rows.jsonl``."""
    from jem_bringup.sweep.engine import TABLE_FILE, read_rows, read_table

    rows: list[dict[str, Any]] = []
    for d in dirs:
        p = Path(d)
        if (p / TABLE_FILE).is_file():
            rows.extend(read_table(p / TABLE_FILE))
        elif read_rows(p):
            rows.extend(read_rows(p).values())
        else:
            raise ReportError(f"{p}: no table.parquet or rows.jsonl (run jem_sweep run first)")
    return rows


def group_name(row: dict[str, Any]) -> str:
    return f"{row.get('scenario') or '?'} ({row.get('law') or '?'})"


def varied_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The scalar numeric ``x.`` columns that take more than one value."""
    names: list[str] = []
    for r in rows:
        names.extend(k for k in r if k.startswith("x.") and k not in names)
    out = []
    for n in names:
        vals = [r.get(n) for r in rows]
        if all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in vals if v is not None
        ):
            nums = {float(v) for v in vals if v is not None}
            if len(nums) > 1:
                out.append(n)
    return out


def _label(column: str) -> str:
    return column[2:]


def _bins(values: np.ndarray) -> np.ndarray:
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    return np.linspace(lo, hi, BINS + 1)


def _success_by_bin(rows, column, edges):  # -> list of (centre, rate, n)
    x = np.array([float(r[column]) for r in rows])
    ok = np.array([r.get("outcome") == "completed" for r in rows])
    idx = np.clip(np.digitize(x, edges[1:-1]), 0, len(edges) - 2)
    out = []
    for b in range(len(edges) - 1):
        m = idx == b
        n = int(m.sum())
        out.append((0.5 * (edges[b] + edges[b + 1]), float(ok[m].mean()) if n else math.nan, n))
    return out


def _max_deflection(r: dict[str, Any]) -> float:
    d = r.get("max_deflection_rad") or []
    vals = [float(v) for v in d if v is not None]
    return max(vals) if vals else math.nan


def _pct(values: list[float], q: float) -> str:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return f"{np.percentile(v, q):.3g}" if v else "n/a"


def _sign_table(
    rows: Sequence[dict[str, Any]], groups: dict[str, list[dict[str, Any]]]
) -> list[str]:
    """Per ``x.<target>.signs`` column and group with failures: how often element i was
    lowered (sign -1) among the runs that did not complete, against among all runs."""
    names: list[str] = []
    for r in rows:
        names.extend(k for k in r if k.endswith(".signs") and k not in names)
    out: list[str] = []
    for name in names:
        for g, rs in groups.items():
            signed = [r for r in rs if isinstance(r.get(name), list)]
            bad = [r for r in signed if r.get("outcome") != "completed"]
            if not bad:
                continue
            n = len(signed[0][name])
            if not out:
                out += [
                    "Signs of the errors (per element: share lowered among the runs that did "
                    "not complete / among all runs):",
                    "",
                ]
            low_bad = np.mean([[v < 0 for v in r[name]] for r in bad], axis=0)
            low_all = np.mean([[v < 0 for v in r[name]] for r in signed], axis=0)
            cells = ", ".join(
                f"{i + 1}: {b:.0%} / {a:.0%}"
                for i, b, a in zip(range(n), low_bad, low_all, strict=True)
            )
            out.append(f"- {g}, {_label(name)} ({len(bad)} runs): {cells}")
    return out + ([""] if out else [])


def write_report(
    dirs: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str] | None = None,
    *,
    title: str = "",
) -> Path:
    """Figures and ``report.md`` of the sweep folders ``dirs`` into ``out``
    (default ``dirs[0]/report``); returns the folder.

    Raises:
        ReportError: a folder without rows.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = load_rows(dirs)
    if not rows:
        raise ReportError("no rows in " + ", ".join(str(d) for d in dirs))
    folder = Path(out) if out else Path(dirs[0]) / "report"
    folder.mkdir(parents=True, exist_ok=True)
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(group_name(r), []).append(r)
    columns = varied_columns(rows)
    lines = [f"# {title or 'Sweep report'}", ""]
    lines += [
        "| group | samples | completed | diverged | failed | error | crashed | success |"
        " max deflection p50 / p95 [rad] | max EE error p50 / p95 [m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g, rs in groups.items():
        count = {k: sum(r.get("outcome") == k for r in rs) for k in OUTCOME_COLOURS}
        done = [r for r in rs if r.get("outcome") == "completed"]
        defl = [_max_deflection(r) for r in done]
        err = [r.get("max_ee_pos_error_m") for r in done]
        lines.append(
            f"| {g} | {len(rs)} | {count['completed']} | {count['diverged']} | {count['failed']}"
            f" | {count['error']} | {count['crashed']} | {count['completed'] / len(rs):.0%}"
            f" | {_pct(defl, 50)} / {_pct(defl, 95)} | {_pct(err, 50)} / {_pct(err, 95)} |"
        )
    lines.append("")

    # Success rate against each varied quantity.
    if columns:
        fig, axes = plt.subplots(1, len(columns), figsize=(4.2 * len(columns), 3.4), squeeze=False)
        for ax, col in zip(axes[0], columns, strict=True):
            with_col = [r for r in rows if r.get(col) is not None]
            edges = _bins(np.array([float(r[col]) for r in with_col]))
            lines += [f"Success rate against {_label(col)} (bin centre: rate, samples):", ""]
            lines += [
                "| group | "
                + " | ".join(f"{0.5 * (a + b):.3g}" for a, b in itertools.pairwise(edges))
                + " |"
            ]
            lines += ["|---|" + "---|" * (len(edges) - 1)]
            for g, rs in groups.items():
                rs = [r for r in rs if r.get(col) is not None]
                if not rs:
                    continue
                stats = _success_by_bin(rs, col, edges)
                ax.plot([c for c, _, _ in stats], [s for _, s, _ in stats], "o-", label=g)
                cells = " | ".join("n/a" if n == 0 else f"{s:.0%} ({n})" for _, s, n in stats)
                lines.append(f"| {g} | {cells} |")
            lines.append("")
            ax.set_xlabel(_label(col))
            ax.set_ylim(-0.05, 1.05)
            ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("success rate (completed)")
        axes[0][-1].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(folder / "success_rate.png", dpi=110)
        plt.close(fig)

    # Distributions of the completed runs.
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for g, rs in groups.items():
        done = [r for r in rs if r.get("outcome") == "completed"]
        for ax, values in zip(
            axes,
            ([_max_deflection(r) for r in done], [r.get("max_ee_pos_error_m") for r in done]),
            strict=True,
        ):
            v = np.array([x for x in values if x is not None and math.isfinite(x) and x > 0])
            if v.size:
                bins = np.logspace(np.log10(v.min()) - 0.05, np.log10(v.max()) + 0.05, 25)
                ax.hist(v, bins=bins, histtype="step", label=f"{g} ({v.size})")
    for ax, name in zip(
        axes, ("max deflection j1-j3 [rad]", "max EE position error [m]"), strict=True
    ):
        ax.set_xscale("log")
        ax.set_xlabel(name)
        ax.set_ylabel("completed runs")
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "distributions.png", dpi=110)
    plt.close(fig)

    # Performance against each varied quantity (completed runs).
    if columns:
        fig, axes = plt.subplots(
            2, len(columns), figsize=(4.2 * len(columns), 6.4), squeeze=False, sharey="row"
        )
        for j, col in enumerate(columns):
            for g, rs in groups.items():
                done = [r for r in rs if r.get("outcome") == "completed" and r.get(col) is not None]
                x = [float(r[col]) for r in done]
                axes[0][j].scatter(x, [r.get("max_ee_pos_error_m") for r in done], s=6, label=g)
                axes[1][j].scatter(x, [_max_deflection(r) for r in done], s=6, label=g)
            axes[1][j].set_xlabel(_label(col))
            for ax in (axes[0][j], axes[1][j]):
                ax.set_yscale("log")
                ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("max EE position error [m]")
        axes[1][0].set_ylabel("max deflection j1-j3 [rad]")
        axes[0][-1].legend(fontsize=8, markerscale=2)
        fig.tight_layout()
        fig.savefig(folder / "error_vs_size.png", dpi=110)
        plt.close(fig)

    # Parameter space by outcome.
    pairs = list(itertools.combinations(columns, 2)) or [(c, c) for c in columns[:1]]
    if pairs:
        fig, axes = plt.subplots(
            len(groups), len(pairs), figsize=(4 * len(pairs), 3.4 * len(groups)), squeeze=False
        )
        for i, (g, rs) in enumerate(groups.items()):
            for j, (cx, cy) in enumerate(pairs):
                ax = axes[i][j]
                for outcome, colour in OUTCOME_COLOURS.items():
                    pts = [
                        (r[cx], r[cy])
                        for r in rs
                        if r.get("outcome") == outcome
                        and r.get(cx) is not None
                        and r.get(cy) is not None
                    ]
                    if pts:
                        xs, ys = zip(*pts, strict=True)
                        ax.scatter(xs, ys, s=9, c=colour, label=f"{outcome} ({len(pts)})")
                ax.set_xlabel(_label(cx))
                ax.set_ylabel(_label(cy))
                ax.set_title(g, fontsize=9)
                ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(folder / "parameter_space.png", dpi=110)
        plt.close(fig)

    lines += _sign_table(rows, groups)
    reasons: dict[str, int] = {}
    for r in rows:
        if r.get("outcome") != "completed":
            key = f"{group_name(r)}: {str(r.get('reason') or '')[:90]}"
            reasons[key] = reasons.get(key, 0) + 1
    if reasons:
        lines += ["Reasons of the runs that did not complete:", ""]
        lines += [f"- {n} x {k}" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1])[:20]]
        lines.append("")
    figures = [
        f
        for f in (
            "success_rate.png",
            "distributions.png",
            "error_vs_size.png",
            "parameter_space.png",
        )
        if (folder / f).is_file()
    ]
    lines += [f"![{f}]({f})" for f in figures]
    (folder / "report.md").write_text("\n".join(lines) + "\n")
    return folder
