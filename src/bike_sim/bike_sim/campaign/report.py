"""``report.md`` and its figures: success envelopes, failures, paper vs improved.

* ``envelope_<plant>_<config>.png``: completed fraction over speed x curve radius (all other
  factors pooled);
* ``factor_<name>_<plant>_<config>.png``: completed fraction over speed x each perturbation
  factor that takes more than one value (distribution factors in quantile bins);
* tables: the same envelopes as numbers, failures by reason and where on the track (progress
  at the fall), and the paired comparison of two configs (same case but the config).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from .spec import FACTORS

__all__ = ["write_report", "envelope"]

_BINS = 5


def _group(rows, key):
    out = defaultdict(list)
    for r in rows:
        out[key(r)].append(r)
    return out


def _factor_levels(rows, name):
    """Distinct values of a factor, or quantile bins when it has many (distributions)."""
    vals = sorted({r[name] for r in rows if r[name] is not None and not
                   (isinstance(r[name], float) and math.isnan(r[name]))})
    if len(vals) <= 12:
        return vals, (lambda x: x), [f"{v:g}" if isinstance(v, float) else str(v)
                                     for v in vals]
    edges = np.quantile(vals, np.linspace(0, 1, _BINS + 1))
    centres = list(range(_BINS))

    def binned(x):
        return int(min(np.searchsorted(edges, x, side="right") - 1, _BINS - 1))
    labels = [f"{edges[i]:.3g}-{edges[i + 1]:.3g}" for i in centres]
    return centres, binned, labels


def envelope(rows, ykey):
    """(speeds, y levels, y labels, completed fraction matrix [y, speed], counts)."""
    speeds, sbin, slabels = _factor_levels(rows, "speed_kmh")
    ylev, ybin, ylabels = _factor_levels(rows, ykey)
    frac = np.full((len(ylev), len(speeds)), np.nan)
    count = np.zeros((len(ylev), len(speeds)), int)
    cells = _group(rows, lambda r: (ybin(r[ykey]), sbin(r["speed_kmh"])))
    for (yv, sv), rs in cells.items():
        if yv in ylev and sv in speeds:
            i, j = ylev.index(yv), speeds.index(sv)
            count[i, j] = len(rs)
            frac[i, j] = sum(bool(r["completed"]) for r in rs) / len(rs)
    return slabels, ylabels, frac, count


#: the heatmaps' colour map: cividis reads the same with red-green colour blindness (the
#: red-yellow-green map it replaces put the failing and the passing cells on the two colours
#: a deuteranope confuses); dark = none completed, yellow = all
HEATMAP_CMAP = "cividis"


def _heatmap(rows, ykey, ylabel, title, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xl, yl, frac, count = envelope(rows, ykey)
    fig, ax = plt.subplots(figsize=(1.2 + 0.8 * len(xl), 1.2 + 0.6 * len(yl)))
    im = ax.imshow(frac, origin="lower", cmap=HEATMAP_CMAP, vmin=0, vmax=1, aspect="auto")
    for i in range(len(yl)):
        for j in range(len(xl)):
            if count[i, j]:   # light text on the dark half of the map, dark on the light
                ax.text(j, i, f"{frac[i, j]:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if frac[i, j] < 0.5 else "black")
    ax.set_xticks(range(len(xl)), xl)
    ax.set_yticks(range(len(yl)), yl)
    ax.set_xlabel("speed [km/h]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label="completed fraction")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return xl, yl, frac, count


def _md_matrix(xl, yl, frac, count, ylabel) -> list[str]:
    lines = [f"| {ylabel} \\ km/h | " + " | ".join(xl) + " |",
             "|---|" + "---|" * len(xl)]
    for i in reversed(range(len(yl))):
        cells = [f"{frac[i, j]:.2f}" if count[i, j] else "-" for j in range(len(xl))]
        lines.append(f"| {yl[i]} | " + " | ".join(cells) + " |")
    return lines


def _varied(rows, name) -> bool:
    return len({repr(r[name]) for r in rows}) > 1


def write_report(rows, spec, summary, out) -> None:
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    lines = [f"# Campaign `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [f"{summary['cases']} cases, {summary['completed']} completed, "
              f"{summary['failed_cases']} not completed ({summary['errors']} errors); "
              f"backend: {summary['backend']}; {summary['wall_time_s']:.1f} s wall time, "
              f"{summary['case_wall_time_s_sum']:.1f} s of case run time.", "",
              "Completed fraction: the share of the cases of a cell that reached the goal "
              "without a fall (all factors not on the axes pooled).", ""]
    groups = _group(rows, lambda r: (r["plant"], r["config"]))
    lines += ["## Success envelopes", ""]
    for (plant, cfg), rs in sorted(groups.items()):
        tag = f"{plant}_{Path(cfg).stem}"
        lines += [f"### {plant} / {cfg}", ""]
        png = figs / f"envelope_{tag}.png"
        mat = _heatmap(rs, "radius_m", "curve radius [m]",
                       f"{plant} / {cfg}: completed fraction", png)
        lines += [f"![envelope](figures/{png.name})", "", "Speed x curve radius:", ""]
        lines += _md_matrix(*mat, "radius m") + [""]
        for name in FACTORS:
            if not _varied(rs, name):
                continue
            png = figs / f"factor_{name}_{tag}.png"
            mat = _heatmap(rs, name, name, f"{plant} / {cfg}: completed fraction", png)
            lines += [f"Speed x {name}:", "", f"![{name}](figures/{png.name})", ""]
            lines += _md_matrix(*mat, name) + [""]
    lines += ["## How and where runs failed", "",
              "Reasons: `lean` (|lean| beyond the fall angle), `slide-out` (lateral friction "
              "demand above mu, point-mass approximation), `off-track` (the MPC reached the end "
              "of the path but the bike is not at the goal), `timeout`, `error` (the case was "
              "rejected, see the `error` column). Progress: arc length of the last position "
              "along the track over its length.", "",
              "| plant / config | track | failed / cases | reasons | progress at fall: "
              "median (min-max) |", "|---|---|---|---|---|"]
    for (plant, cfg, track), rs in sorted(_group(
            rows, lambda r: (r["plant"], r["config"], r["track"])).items()):
        failed = [r for r in rs if not r["completed"]]
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(
            Counter(r["fail_reason"] for r in failed).items())) or "-"
        prog = [r["progress"] for r in failed if r["fell"] and math.isfinite(r["progress"])]
        where = (f"{np.median(prog):.2f} ({min(prog):.2f}-{max(prog):.2f})" if prog else "-")
        lines.append(f"| {plant} / {cfg} | {track} | {len(failed)} / {len(rs)} | {reasons} | "
                     f"{where} |")
    lines += [""]
    lines += _comparison(rows)
    (out / "report.md").write_text("\n".join(lines) + "\n")


def _comparison(rows) -> list[str]:
    cfgs = sorted({r["config"] for r in rows})
    if len(cfgs) < 2:
        return []
    a, b = ("paper", "improved") if {"paper", "improved"} <= set(cfgs) else cfgs[:2]
    lines = [f"## {a} vs {b}", "",
             "Per speed: completed fraction of each config, and the paired cases (identical "
             f"but for the config): `{b} only` completed with {b} and not with {a}.", "",
             f"| speed km/h | {a} | {b} | pairs | {b} only | {a} only |",
             "|---|---|---|---|---|---|"]

    def key(r):
        return tuple((k, repr(r[k])) for k in ("plant", "track", "radius_m", "speed_kmh",
                                               "seed", "draw", *FACTORS))
    by = {c: {key(r): r for r in rows if r["config"] == c} for c in (a, b)}
    for v in sorted({r["speed_kmh"] for r in rows}):
        fa = [r["completed"] for r in by[a].values() if r["speed_kmh"] == v]
        fb = [r["completed"] for r in by[b].values() if r["speed_kmh"] == v]
        pairs = [(by[a][k], by[b][k]) for k in by[a] if k in by[b]
                 and by[a][k]["speed_kmh"] == v]
        only_b = sum(rb["completed"] and not ra["completed"] for ra, rb in pairs)
        only_a = sum(ra["completed"] and not rb["completed"] for ra, rb in pairs)
        lines.append(f"| {v:g} | {np.mean(fa) if fa else math.nan:.2f} | "
                     f"{np.mean(fb) if fb else math.nan:.2f} | {len(pairs)} | {only_b} | "
                     f"{only_a} |")
    return lines + [""]
