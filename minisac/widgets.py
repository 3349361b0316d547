"""Interactive figures for JupyterLab: a slider that redraws a matplotlib figure.

Every slider in the course has a static twin (a multi-panel figure over several values) in the
same notebook, for readers without a live kernel. The slider cell's stored output is a widget
view plus a fixed text line, so strict nbval compares nothing that varies.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

__all__ = ["slider", "render_png"]


def slider(
    draw: Callable[[float], None],
    name: str = "alpha",
    values: Sequence[float] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0),
    value: float | None = None,
    description: str | None = None,
):
    """Show a slider over ``values`` and redraw ``draw(value)`` whenever it moves.

    Args:
        draw: draws one matplotlib figure for a value (returning it, or on the current figure);
            a ``plt.show()`` inside it is harmless.
        name: what the slider controls (shown as its label).
        values: the values the slider steps through (a SelectionSlider: any spacing works).
        value: the initial value; the middle one if omitted.
    Displays the widget and returns None (so a cell ending in ``slider(...)`` shows it once).
    """
    import ipywidgets as w
    from IPython.display import display

    values = list(values)
    if not values:
        raise ValueError("slider needs at least one value")
    if value is None:
        value = values[len(values) // 2]
    if value not in values:
        raise ValueError(f"initial value {value!r} is not one of the slider values {values}")

    control = w.SelectionSlider(
        options=[(f"{v:g}", v) for v in values],
        value=value,
        description=description or name,
        continuous_update=False,
        layout=w.Layout(width="480px"),
    )
    control.add_class("minisac-slider")
    image = w.Image(format="png")
    image.add_class("minisac-slider-figure")

    def redraw(change=None) -> None:
        image.value = render_png(draw, control.value)

    control.observe(redraw, names="value")
    redraw()
    box = w.VBox([control, image])
    box.add_class("minisac-slider-box")
    bundle = dict(box._repr_mimebundle_() or {})
    bundle["text/plain"] = f"[interactive figure: move the {name} slider in JupyterLab]"
    display(bundle, raw=True)


def render_png(draw: Callable[[float], object], value: float) -> bytes:
    """Run ``draw(value)`` and return the figure it made as PNG bytes, without displaying it.

    ``draw`` may return the Figure or just draw on the current one; a ``plt.show()`` inside it
    is ignored here, so the same function can also draw the static figures of a notebook.
    """
    import io

    import matplotlib.pyplot as plt

    show = plt.show
    plt.show = lambda *args, **kwargs: None
    try:
        before = set(plt.get_fignums())
        result = draw(value)
        fig = result if hasattr(result, "savefig") else plt.gcf()
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    finally:
        plt.show = show
        for num in set(plt.get_fignums()) - before:
            plt.close(num)
    return buffer.getvalue()
