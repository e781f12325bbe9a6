"""Optional features and the pip extra that installs each.

The core install (``pip install dualarm``) runs every scenario, sweep, map, field picture and
GIF. Heavy features live in extras; a command that needs a missing one stops before any
simulation with exit status 2 and one line naming the extra (:func:`require`).
"""

from __future__ import annotations

import importlib.util
import sys

from dualarm.errors import ScenarioError

# importable module → (pip extra, what it provides)
EXTRAS: dict[str, tuple[str, str]] = {
    "mujoco": ("robot", "MuJoCo (the arms' physics)"),
    "distributed": ("cluster", "Dask distributed"),
    "plotly": ("view", "plotly (the interactive page)"),
    "imageio_ffmpeg": ("video", "imageio-ffmpeg (MP4 output)"),
    "qpsolvers": ("baseline", "qpsolvers (the QP of the cbf_qp law)"),
    "daqp": ("baseline", "DAQP (the QP solver of the cbf_qp law)"),
}


def available(module: str) -> bool:
    """Whether ``module`` can be imported, without importing it."""
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def install_hint(module: str) -> str:
    """The pip command that installs the extra providing ``module``."""
    extra, _ = EXTRAS[module]
    return f'pip install "dualarm[{extra}]"'


def require(module: str, field: str) -> None:
    """Raise a :class:`ScenarioError` on ``field`` naming the extra when ``module`` is missing."""
    if not available(module):
        _, what = EXTRAS[module]
        raise ScenarioError(field, f"needs {what}, which is not installed: {install_hint(module)}")
