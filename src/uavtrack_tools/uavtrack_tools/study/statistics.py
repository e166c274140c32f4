"""The report's statistics over seeds (numpy and scipy only).

* ``rmse_band(sq)``: ``RMSE_k = sqrt(mean_s sq[s, k])`` with a 95% confidence band over the seeds: the 2.5 and
  97.5 percentiles of ``RMSE_k`` over bootstrap resamples of the seeds (positive, as a log axis needs);
* ``nees_bounds(S)``: for a consistent filter ``S * mean_s NEES_k ~ chi2(4 S)``, so the per-step mean NEES
  lies in ``[chi2_0.025(4S), chi2_0.975(4S)] / S`` with probability 0.95;
* ``paired(a, b)``: two controllers on the same seeds: the per-seed ratio ``r_s = rmse_a,s / rmse_b,s``,
  its mean and median, ``a``'s win fraction (``r_s < 1``) and a bootstrap 95% interval of the mean ratio
  (2000 resamples of the seeds, a fixed generator: the report is reproducible).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

BOOTSTRAP_RESAMPLES = 2000
BAND_RESAMPLES = 200


def rmse_band(sq: np.ndarray, resamples: int = BAND_RESAMPLES) -> tuple:
    """``(rmse, low, high)`` per step of the squared errors ``sq`` (seeds, steps)."""
    seeds = sq.shape[0]
    rng = np.random.default_rng(0)
    means = np.empty((resamples, sq.shape[1]))
    for b in range(resamples):
        means[b] = sq[rng.integers(0, seeds, seeds)].mean(axis=0)
    low, high = np.sqrt(np.percentile(means, [2.5, 97.5], axis=0))
    return np.sqrt(sq.mean(axis=0)), low, high


def nees_bounds(seeds: int, dof: int = 4) -> tuple:
    """The 95% interval of the mean NEES over ``seeds`` consistent runs (``dof`` states)."""
    return (float(stats.chi2.ppf(0.025, dof * seeds) / seeds), float(stats.chi2.ppf(0.975, dof * seeds) / seeds))


def paired(rmse_a: dict, rmse_b: dict) -> dict | None:
    """``rmse_a``, ``rmse_b``: seed -> that seed's RMSE. Figures on the seeds both have (None if there are none)."""
    seeds = sorted(set(rmse_a) & set(rmse_b))
    if not seeds:
        return None
    ratio = np.array([rmse_a[s] / rmse_b[s] for s in seeds])
    rng = np.random.default_rng(0)
    means = ratio[rng.integers(0, ratio.size, (BOOTSTRAP_RESAMPLES, ratio.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return {"seeds": len(seeds), "ratio_mean": float(ratio.mean()), "ratio_median": float(np.median(ratio)),
            "win_fraction": float(np.mean(ratio < 1.0)), "ratio_mean_ci95": [float(low), float(high)]}


def axis_rows(cells: list, key: str, controllers: list, figures: tuple) -> list:
    """One grid axis: per value and controller, each figure averaged over the cells at that value (the other
    axes' points; a cell without that figure, one of many targets for a single target's figure or the reverse,
    left out): ``[(value, controller, cells, {figure: mean})]`` in the grid's order."""
    out = []
    values = []
    for cell in cells:
        if cell["params"][key] not in values:
            values.append(cell["params"][key])
    for value in values:
        for controller in controllers:
            chosen = [c for c in cells if c["params"][key] == value and c["controller"] == controller]
            means = {}
            for f in figures:
                known = [c[f] for c in chosen if c.get(f) is not None]
                means[f] = float(np.mean(known)) if known else None
            out.append((value, controller, len(chosen), means))
    return out
