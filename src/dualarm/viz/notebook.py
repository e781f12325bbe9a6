"""Inline display in Jupyter without depending on IPython.

dualarm draws with matplotlib's Agg backend (files, CI), which also applies inside a notebook;
there a returned Figure would print as text. When an IPython shell is running, this registers
a PNG formatter for matplotlib figures (what ``%matplotlib inline`` does), so ``traj.plot()``
shows the figure. Animations and pages display through their own ``_repr_html_``.
"""

from __future__ import annotations

import sys


def ipython_shell():
    """The running IPython shell, or None (IPython is never imported here)."""
    module = sys.modules.get("IPython")
    get = getattr(module, "get_ipython", None)
    return get() if get is not None else None


def register_figure_display() -> bool:
    """Show matplotlib figures as PNG in the running IPython shell; False if there is none."""
    shell = ipython_shell()
    if shell is None:
        return False
    from matplotlib.figure import Figure

    png = shell.display_formatter.formatters["image/png"]
    png.for_type(Figure, _figure_png)
    return True


def _figure_png(fig) -> bytes:
    from io import BytesIO

    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return buf.getvalue()
