"""The one place gonioflow sets up matplotlib (off-screen, Agg) and turns a figure into PNG bytes.

matplotlib is imported only when a plot is drawn, so commands that draw nothing start fast.

Examples
--------
>>> plt = pyplot()
>>> fig, ax = plt.subplots()
>>> _ = ax.plot([0, 1], [0, 1])
>>> png_bytes(fig)[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
True
"""

from __future__ import annotations

import io
from pathlib import PurePath
from typing import Any

__all__ = ["axes_title", "display_name", "legend_below", "margins_in", "panels", "png_bytes",
           "pyplot"]

#: The figures :func:`panels` hands out again, by their key (one of each shape per process).
_REUSED: dict[tuple, tuple[Any, Any]] = {}


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the off-screen Agg backend (no display needed).

    Examples
    --------
    >>> pyplot().get_backend().lower()
    'agg'
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig: Any, *, dpi: int = 100, close: bool = True) -> bytes:
    """The figure as PNG bytes; then, unless ``close`` is False, the figure is closed.

    A figure of :func:`panels` made for reuse is not closed but cleared (its data freed, its
    panels kept for the next plot).

    Examples
    --------
    >>> fig = pyplot().figure()
    >>> len(png_bytes(fig, dpi=50)) > 100
    True
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    if close:
        if any(made[0] is fig for made in _REUSED.values()):  # a few figures: cleared, kept
            _clear(fig)
        else:
            pyplot().close(fig)
    return buf.getvalue()


def panels(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float],
           reuse: str | None = None, **kwargs: Any) -> tuple[Any, Any]:
    """``nrows x ncols`` panels, on a new figure or, with ``reuse``, on a figure made once.

    Without ``reuse``: ``pyplot().subplots(nrows, ncols, figsize=figsize, **kwargs)``, a new
    figure the caller closes. With ``reuse`` (a name, such as ``"overlay"``): this process's
    figure of that name and shape, made the first time and handed back every later time, resized
    to ``figsize`` and cleared of everything drawn on it (the lines, patches, collections,
    texts, images, tables, containers and legends of its panels and of the figure; limits
    autoscaled again, the colour cycle restarted, every panel visible). Titles, axis labels,
    tick settings, aspect and margins stay as the last plot set them: a plot drawn on it sets
    every one it uses (as gonioflow's do). Drawn so, it gives the same picture as on a new
    figure (the tests compare the PNG bytes) at about half the cost: its panels and their ticks
    are made once. :func:`png_bytes` clears it after saving (its data is not kept); it is not
    pyplot's and is never closed. Not for panels added later (colour bars, insets), nor for
    threads drawing at once.

    Examples
    --------
    >>> fig, ax = panels(figsize=(4.0, 3.0), reuse="example")
    >>> _ = ax.plot([0, 1], [0, 2])
    >>> first = png_bytes(fig, dpi=50)
    >>> len(ax.lines)                    # cleared once saved
    0
    >>> again, ax2 = panels(figsize=(4.0, 3.0), reuse="example")
    >>> again is fig, ax2 is ax
    (True, True)
    >>> _ = ax2.plot([0, 1], [0, 2])
    >>> png_bytes(again, dpi=50) == first
    True
    """
    if reuse is None:
        return pyplot().subplots(nrows, ncols, figsize=figsize, **kwargs)
    key = (reuse, nrows, ncols, repr(sorted(kwargs.items())))
    made = _REUSED.get(key)
    if made is None:
        from matplotlib.figure import Figure

        pyplot()  # the Agg backend
        fig = Figure(figsize=figsize)
        made = _REUSED[key] = (fig, fig.subplots(nrows, ncols, **kwargs))
        return made
    _clear(made[0])
    if tuple(float(v) for v in made[0].get_size_inches()) != tuple(map(float, figsize)):
        made[0].set_size_inches(figsize)
    return made


def _clear(fig: Any) -> None:
    """Remove what was drawn on a reused figure; its panels as new (see :func:`panels`)."""
    for artist in [*fig.legends, *fig.texts, *fig.lines, *fig.patches, *fig.images]:
        artist.remove()
    for ax in fig.axes:
        for artist in [*ax.lines, *ax.patches, *ax.collections, *ax.texts, *ax.images,
                       *ax.tables, *ax.artists]:
            artist.remove()
        ax.containers.clear()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.relim()
        ax.set_autoscale_on(True)
        ax.set_prop_cycle(None)  # the next line takes the first colour again
        ax.set_visible(True)


def axes_title(ax: Any, text: str, **kwargs: Any) -> Any:
    """Put ``text`` above a panel at the panel's top edge (``set_title`` with ``y=1.0``).

    matplotlib otherwise measures every tick label of the panel at each drawing to lift the
    title over ticks drawn on top (or over an axis offset text such as "1e-5" it would
    overlap); gonioflow's panels have their ticks below and left, so the title lands where
    matplotlib would put it, and drawing a report is a fifth faster. A long title over data
    that needs an offset text may touch it.
    ``kwargs`` are :meth:`matplotlib.axes.Axes.set_title`'s (``fontsize``, ``loc``, ...).

    Examples
    --------
    >>> fig, ax = pyplot().subplots()
    >>> axes_title(ax, "knee flexion (deg)", fontsize=10).get_text()
    'knee flexion (deg)'
    >>> pyplot().close(fig)
    """
    return ax.set_title(text, y=1.0, **kwargs)


def margins_in(fig: Any, *, left: float = 0.8, right: float = 0.2, top: float = 0.6,
               bottom: float = 0.55, wspace: float = 0.2, hspace: float = 0.2) -> None:
    """Fixed margins around a figure's panels, in inches (a layout engine's cost without it).

    matplotlib's constrained and tight layouts measure every tick label before drawing, which
    is most of a report's drawing time; the report's figures have a known shape, so their
    margins are set once here. ``wspace`` and ``hspace`` are fractions of a panel's width and
    height, as in :meth:`matplotlib.figure.Figure.subplots_adjust`.

    Examples
    --------
    >>> fig = pyplot().figure(figsize=(10, 5))
    >>> margins_in(fig, left=1.0, right=0.5, top=0.5, bottom=1.0)
    >>> p = fig.subplotpars
    >>> [round(float(v), 6) for v in (p.left, p.right, p.top, p.bottom)]
    [0.1, 0.95, 0.9, 0.2]
    >>> pyplot().close(fig)
    """
    width, height = (float(v) for v in fig.get_size_inches())
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, top=1.0 - top / height,
                        bottom=bottom / height, wspace=wspace, hspace=hspace)


def legend_below(fig: Any, axes: Any, *, ncol: int = 6, fontsize: float = 9) -> int:
    """One legend for the figure, centred at its foot, below the panels: it never covers data.

    Each label once (the first artist carrying it), labels starting with ``_`` left out.
    Returns the legend's rows (0 without labels), for the bottom margin it needs (about 0.22 in
    a row at 9 pt).

    Examples
    --------
    >>> fig, ax = pyplot().subplots()
    >>> _ = ax.plot([0, 1], label="a"), ax.plot([1, 0], label="a"), ax.plot([0, 0], label="b")
    >>> legend_below(fig, ax, ncol=1), [t.get_text() for t in fig.legends[0].get_texts()]
    (2, ['a', 'b'])
    >>> pyplot().close(fig)
    """
    import numpy as np

    seen: dict[str, object] = {}
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab and not lab.startswith("_"):
                seen.setdefault(lab, h)
    if not seen:
        return 0
    cols = max(1, min(len(seen), int(ncol)))
    fig.legend(list(seen.values()), list(seen), loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=cols, fontsize=fontsize, frameon=False, borderaxespad=0.3)
    return -(-len(seen) // cols)


def display_name(source: object) -> str:
    """A file's name for a plot title or a page: the last path component, never a cut path.

    Examples
    --------
    >>> display_name("/home/a/very/long/path/06_heel_slide.txt")
    '06_heel_slide.txt'
    >>> display_name("<stdin>")
    '<stdin>'
    """
    text = str(source)
    name = PurePath(text).name
    return name or text
