"""Built-in observers, and the picture options they share (:func:`look_options`)."""

from __future__ import annotations

from typing import Any

from granplug import Option


def _width_ok(width: Any) -> bool:
    # granplug.app.widths, not the pictures: matplotlib stays out of a run's own process
    from granplug.app.widths import width_ok

    return width_ok(width)


def _style_ok(style: Any) -> bool:
    if isinstance(style, dict):
        return all(isinstance(k, str) for k in style)
    import matplotlib.style

    return style in matplotlib.style.available or style.endswith(".mplstyle")


def look_options() -> dict[str, Option]:
    """The options every picture-drawing observer takes, beside its ``dpi``: ``width`` (inches,
    a length such as "8.6cm", or a preset "single", "onehalf", "double"), ``font_size``
    (points) and ``style`` (a matplotlib style's name or a table of rcParams), and ``title``
    (the pictures' title: by default the scenario's own, ``""`` for none)."""
    return {
        "width": Option(
            (float, str),
            None,
            "width of the picture: inches, a length ('8.6cm', '86mm') or 'single' (3.4 in), "
            "'onehalf' (5.5 in), 'double' (7.0 in); default the picture's own",
            check=_width_ok,
            expect="a positive number of inches, a length such as '8.6cm', or one of "
            "single, onehalf, double",
        ),
        "font_size": Option(
            float,
            None,
            "base font size of the picture, points (default matplotlib's, 10)",
            check=lambda x: 3.0 <= x <= 72.0,
            expect="a font size from 3 to 72 points",
        ),
        "style": Option(
            (str, dict),
            None,
            "matplotlib style of the picture: a style's name (e.g. 'seaborn-v0_8-paper'), an "
            ".mplstyle file, or a table of rcParams",
            check=_style_ok,
            expect="a name from matplotlib.style.available, an .mplstyle file or a table",
        ),
        "title": Option(
            str,
            None,
            "title of the picture (default: the scenario's title; '' for none)",
        ),
    }


def look(observer: Any) -> dict[str, Any]:
    """``width``, ``font_size`` and ``style`` of ``observer``'s options, for a picture
    function."""
    return {k: observer.opts[k] for k in ("width", "font_size", "style")}


def title_of(observer: Any, what: str | None = None) -> str | None:
    """The title of ``observer``'s picture: its ``title`` option if given (``""``: no title),
    else the scenario's title (``observer.scenario["title"]``), after ``what`` the picture
    shows on a line of its own if given; None (the picture's own title) without either."""
    given = observer.opts.get("title")
    if given is not None:
        return given
    scenario = getattr(observer, "scenario", None) or {}
    own = scenario.get("title") or None
    if what is None:
        return own
    return f"{what}\n{own}" if own else what
