"""PNG plots of Princeton curves (matplotlib is optional: a clear error when missing)."""

from __future__ import annotations

import os

from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_path


def plot_princeton(results: dict[str, dict], path: str | os.PathLike, title: str = "Princeton benchmark") -> None:
    """Plot ``{label: evaluate_map(...) result}`` curves (fraction within r vs r) into a PNG."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise NRPInputError(
            "plotting needs matplotlib, which is not installed. Fix: pip install matplotlib "
            "(or pip install 'nrp[plot]'), or drop --plot."
        ) from None
    fig, ax = plt.subplots(figsize=(5, 4), dpi=120)
    for label, res in results.items():
        pc = res["princeton"]
        ax.plot(pc["radii"], pc["fraction"], label=f"{label} (AUC {res['princeton_auc']:.3f})")
    ax.set_xlabel(
        f"geodesic error / {'sqrt(area)' if results and next(iter(results.values())).get('normalize') != 'diameter' else 'diameter'}"
    )
    ax.set_ylabel("fraction of correspondences")
    ax.set_xlim(0, 0.25)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
