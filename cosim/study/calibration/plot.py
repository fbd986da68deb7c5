"""The plots of a calibration: the loss over the evaluations, and its landscape for one or two unknowns."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["plot_calibration"]


def plot_calibration(plan: object, evaluations: pd.DataFrame, directory: str | Path) -> list[Path]:
    """Draw ``loss.png`` (every evaluation's loss and the best so far, log scale) and, for one
    or two unknowns, ``landscape.png`` (the loss against the unknown; for two, the evaluated
    points coloured by the log of the loss, the best one marked). Returns the files drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    targets = [p.target for p in plan.spec.parameters]  # type: ignore[attr-defined]
    searched = evaluations[evaluations["phase"] != "before"].sort_values("index")
    loss = searched["loss"].to_numpy(dtype=float)
    floor = max(np.nanmin(loss[loss > 0]) if np.any(loss > 0) else 1e-300, 1e-300)
    shown = np.maximum(loss, floor)
    drawn = []
    figure, axes = plt.subplots(figsize=(7, 4))
    axes.semilogy(searched["index"], shown, ".", color="0.6", label="evaluation")
    axes.semilogy(searched["index"], np.minimum.accumulate(shown), "-", color="C0", label="best so far")
    before = evaluations[evaluations["phase"] == "before"]["loss"]
    if len(before) and np.isfinite(before.iloc[0]):
        axes.axhline(max(float(before.iloc[0]), floor), color="C3", linestyle="--", label="the scenario as it is")
    axes.set_xlabel("evaluation")
    axes.set_ylabel("loss (weighted mean of squared residuals)")
    axes.set_title(f"{plan.scenario.name}: calibration {plan.spec.name}")  # type: ignore[attr-defined]
    axes.legend()
    figure.tight_layout()
    path = directory / "loss.png"
    figure.savefig(path, dpi=110)
    plt.close(figure)
    drawn.append(path)
    if len(targets) in (1, 2) and len(searched):
        figure, axes = plt.subplots(figsize=(6, 4.5))
        best = searched.loc[searched["loss"].idxmin()]
        scales = [p.log for p in plan.spec.parameters]  # type: ignore[attr-defined]
        if len(targets) == 1:
            order = searched.sort_values(targets[0])
            axes.plot(order[targets[0]], np.maximum(order["loss"], floor), ".", color="C0")
            axes.plot([best[targets[0]]], [max(best["loss"], floor)], "*", color="C3", markersize=12, label="best")
            axes.set_yscale("log")
            axes.set_xlabel(targets[0])
            axes.set_ylabel("loss")
        else:
            points = axes.scatter(searched[targets[0]], searched[targets[1]], c=np.log10(shown), cmap="viridis", s=14)
            axes.plot([best[targets[0]]], [best[targets[1]]], "*", color="C3", markersize=14, label="best")
            figure.colorbar(points, label="log10 loss")
            axes.set_xlabel(targets[0])
            axes.set_ylabel(targets[1])
            if scales[1]:
                axes.set_yscale("log")
        if scales[0]:
            axes.set_xscale("log")
        axes.legend()
        axes.set_title("loss landscape (evaluated points)")
        figure.tight_layout()
        path = directory / "landscape.png"
        figure.savefig(path, dpi=110)
        plt.close(figure)
        drawn.append(path)
    return drawn
