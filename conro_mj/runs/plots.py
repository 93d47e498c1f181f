"""Figures of batch results (matplotlib, drawn off-screen): what a user wants at a glance."""

from __future__ import annotations

import io
from pathlib import Path

from conro_mj.errors import InputError
from conro_mj.paths import write_files

__all__ = ["FORMATS", "atlas_figure"]

FORMATS = (".png", ".svg", ".pdf")


def atlas_figure(rows: list[dict], path: str | Path, title: str = "") -> Path:
    """Displacement in 20 s against each shape's own length, moved / not / tipped / not
    physical told apart, with the line a shape must reach to count as moved; written whole
    (paths.write_files)."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"a plot is one of {', '.join(FORMATS)}, got {path.name!r}")
    import matplotlib

    matplotlib.use("Agg")  # no display needed
    from matplotlib.figure import Figure

    ok = [r for r in rows if r.get("error") == "" and r.get("robot_length_m") not in ("", None)]
    groups = {
        "moved its length": [r for r in ok if r["moved"]],
        "did not": [r for r in ok if not r["moved"] and not r["tipped"] and r["physical"]],
        "tipped": [r for r in ok if r["tipped"]],
        "not physical": [r for r in ok if not r["physical"] and not r["tipped"]],
    }
    style = {"moved its length": ("tab:green", "o"), "did not": ("tab:gray", "o"),
             "tipped": ("tab:red", "x"), "not physical": ("tab:purple", "s")}
    fig = Figure(figsize=(6.4, 4.4), dpi=120)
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
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix[1:].lower(), bbox_inches="tight")
    write_files({path: buf.getvalue()}, "the plot")
    return path
