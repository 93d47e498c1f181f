"""Figures of batch results (matplotlib, drawn off-screen): what a user wants at a glance."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from conro_mj.errors import InputError
from conro_mj.paths import write_files

__all__ = ["FORMATS", "atlas_figure", "sweep_figure", "walk_figure"]

FORMATS = (".png", ".svg", ".pdf")


def _check(path: Path) -> None:
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"a plot is one of {', '.join(FORMATS)}, got {path.name!r}")


def _figure(width: float, height: float):
    """A matplotlib Figure of its own (no pyplot, so no backend is chosen for the caller's
    process), which saves to any of FORMATS."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=120)


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix[1:].lower(), bbox_inches="tight")
    write_files({path: buf.getvalue()}, "the plot")
    return path


def walk_figure(walk, path: str | Path, title: str = "", goal=None, estimated=None) -> Path:
    """The top view of a walk: the centre of mass's path (sampled at 10 Hz), its start and
    end, and the gait's heading from the start, on a 0.1 m grid (about a module's length).
    A closed-loop walk adds its `goal` and the path the controller `estimated` (dead
    reckoning), both (x, y) from the start in the world frame."""
    from matplotlib.ticker import MultipleLocator

    path = Path(path)
    _check(path)
    xy = walk.com_path[:, :2] - walk.com_path[0, :2]
    fig = _figure(5.6, 5.0)
    ax = fig.subplots()
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue", lw=1.5, label="centre of mass")
    ax.plot(0, 0, "o", color="tab:green", label="start")
    ax.plot(xy[-1, 0], xy[-1, 1], "s", color="tab:red", label="end")
    shown = [xy]
    if estimated is not None and len(estimated):
        est = np.asarray(estimated)
        ax.plot(est[:, 0], est[:, 1], "--", color="tab:orange", lw=1.0,
                label="the controller's estimate")
        shown.append(est)
    if goal is not None:
        ax.plot(goal[0], goal[1], "*", color="tab:purple", ms=12, label="goal")
        shown.append(np.asarray(goal, dtype=float).reshape(1, 2))
    reach = max(0.1, float(max(abs(a).max() for a in shown)) * 1.1)
    h = walk.heading[:2] / max(1e-12, float((walk.heading[:2] ** 2).sum()) ** 0.5)
    ax.annotate("", xy=(h[0] * reach * 0.6, h[1] * reach * 0.6), xytext=(0, 0),
                arrowprops={"arrowstyle": "->", "color": "k"})
    ax.text(h[0] * reach * 0.62, h[1] * reach * 0.62, "heading", fontsize=8)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    near = reach <= 6.0  # else a far goal: about ten major lines a side, no module grid
    step = (0.1 if reach <= 0.6 else 0.25 if reach <= 1.5 else 1.0) if near else float(
        10.0 ** math.floor(math.log10(reach / 2.0)))
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MultipleLocator(step))
        if near:
            axis.set_minor_locator(MultipleLocator(0.1))  # about one module's length
    ax.grid(which="major", alpha=0.4)
    ax.grid(which="minor", alpha=0.12)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{walk.distance_m:.3f} m along the heading in {walk.seconds:g} s")
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def atlas_figure(rows: list[dict], path: str | Path, title: str = "") -> Path:
    """Displacement in 20 s against each shape's own length, moved / not / tipped / not
    physical told apart, with the line a shape must reach to count as moved; written whole
    (paths.write_files)."""
    path = Path(path)
    _check(path)
    ok = [r for r in rows if r.get("error") == "" and r.get("robot_length_m") not in ("", None)]
    groups = {
        "moved its length": [r for r in ok if r["moved"]],
        "did not": [r for r in ok if not r["moved"] and not r["tipped"] and r["physical"]],
        "tipped": [r for r in ok if r["tipped"]],
        "not physical": [r for r in ok if not r["physical"] and not r["tipped"]],
    }
    style = {"moved its length": ("tab:green", "o"), "did not": ("tab:gray", "o"),
             "tipped": ("tab:red", "x"), "not physical": ("tab:purple", "s")}
    fig = _figure(6.4, 4.4)
    ax = fig.subplots()
    for name, group in groups.items():
        if group:
            color, marker = style[name]
            ax.scatter([r["robot_length_m"] for r in group], [r["displacement_m"] for r in group],
                       s=10, c=color, marker=marker, alpha=0.6, label=f"{name} ({len(group)})")
    if ok:
        top = max(r["robot_length_m"] for r in ok) * 1.05
        ax.plot([0, top], [0, top], "k--", lw=1, label="its own length")
    ax.set_xlabel("robot length (m): the longer side of its footprint")
    ax.set_ylabel("displacement of the centre of mass (m)")
    moved = len(groups["moved its length"])
    ax.set_title(title or f"{moved} of {len(rows)} shapes moved their own length")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def sweep_figure(rows: list[dict], path: str | Path, title: str = "") -> Path:
    """A sweep at a glance: a panel per robot, distance along the heading against the
    gait's period scale, a line per amplitude scale and floor friction; tipped runs drawn
    as crosses, runs that were not physical as hollow squares, failed runs left out (and
    counted in the title). Written whole (paths.write_files)."""
    path = Path(path)
    _check(path)
    ok = [r for r in rows if r.get("error") in ("", None) and r.get("distance_m") not in ("", None)]
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    if not robots:
        raise InputError("a sweep plot needs at least one row")
    cols = min(3, len(robots))
    fig = _figure(4.2 * cols, 3.4 * (-(-len(robots) // cols)))
    axes = np.atleast_1d(fig.subplots(-(-len(robots) // cols), cols, squeeze=False)).ravel()
    frictions = sorted({r["friction"] for r in ok})
    amplitudes = sorted({r["amplitude_scale"] for r in ok})
    colours = {a: f"C{i % 10}" for i, a in enumerate(amplitudes)}
    dashes = {f: ("-", "--", ":", "-.")[i % 4] for i, f in enumerate(frictions)}
    for ax, robot in zip(axes, robots, strict=False):
        mine = [r for r in ok if r["robot"] == robot]
        for a in amplitudes:
            for f in frictions:
                line = sorted((r for r in mine if r["amplitude_scale"] == a
                               and r["friction"] == f), key=lambda r: r["period_scale"])
                if not line:
                    continue
                label = f"amplitude x{a:g}" + (f", friction {f:g}" if len(frictions) > 1 else "")
                ax.plot([r["period_scale"] for r in line], [r["distance_m"] for r in line],
                        dashes[f], marker="o", ms=3, color=colours[a], label=label)
                for r in line:
                    if r["tipped"]:
                        ax.plot(r["period_scale"], r["distance_m"], "x", color="k", ms=8)
                    elif not r.get("physical", True):
                        ax.plot(r["period_scale"], r["distance_m"], "s", mfc="none",
                                color="tab:purple", ms=8)
        if not mine:
            ax.text(0.5, 0.5, "no run succeeded\n(see the CSV's error column)",
                    ha="center", va="center", transform=ax.transAxes, fontsize=9)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(robot, fontsize=10)
        ax.set_xlabel("period scale")
        ax.set_ylabel("distance along the heading (m)")
        ax.grid(alpha=0.3)
        if mine:
            ax.legend(fontsize=7, loc="best")
    for ax in axes[len(robots):]:
        ax.set_visible(False)
    failed = len(rows) - len(ok)
    fig.suptitle(title or f"{_count(len(ok), 'run')}" + (f", {failed} failed" if failed else "")
                 + " (x: tipped, hollow square: not physical)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")
