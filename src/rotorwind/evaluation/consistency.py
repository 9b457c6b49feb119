"""Do the error bars mean what they say?  Coverage, NEES and turbulence spectra of an estimate.

- ``coverage_2sigma``: per component, the fraction of samples whose error is within 2 sigma
  (0.954 for a Gaussian error with the stated sigma);
- ``mean_nees``: the normalised estimation error squared e^T P^-1 e of the 3-D wind, averaged
  over the samples (3 for a consistent estimator).  Over an ensemble of M runs the average of M
  independent NEES values lies in chi^2(3M)/M with the stated probability (`nees_band`);
- ``turbulence_psd``: Welch spectra (scipy.signal.welch, mean removed) of the estimated and the
  true wind, to see up to which frequency the turbulence is resolved.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal, stats

from ..errors import LogFormatError


def _mask(t, start: float):
    keep = np.asarray(t) >= start
    return keep if keep.any() else np.ones_like(keep, dtype=bool)


def coverage_2sigma(err: np.ndarray, std: np.ndarray) -> list[float]:
    """Fraction of samples with |err| <= 2 std, per component; err, std (N, 3) [m/s]."""
    err, std = np.asarray(err), np.asarray(std)
    if err.shape != std.shape:
        raise LogFormatError(f"coverage: error {err.shape} and std {std.shape} differ in shape")
    return (np.abs(err) <= 2.0 * std).mean(0).tolist()


def nees(err: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """e^T P^-1 e per sample (N,) for err (N, 3) [m/s] and cov (N, 3, 3) [m^2/s^2]."""
    return np.einsum("ni,ni->n", err, np.linalg.solve(cov, err[..., None])[..., 0])


def mean_nees(err: np.ndarray, cov: np.ndarray) -> float:
    """Mean NEES of the 3-D wind error over the samples (3 when consistent)."""
    return float(nees(err, cov).mean())


def nees_band(runs: int, dof: int = 3, level: float = 0.95) -> tuple[float, float]:
    """Two-sided `level` interval of the average of `runs` independent chi^2(dof) NEES values."""
    a = 0.5 * (1.0 - level)
    lo, hi = stats.chi2.ppf([a, 1.0 - a], dof * runs)
    return float(lo / runs), float(hi / runs)


def consistency(t, wind, truth, std, cov=None, start: float = 0.0) -> dict:
    """coverage_2sigma (per component) and mean NEES over t >= start (NEES needs cov)."""
    keep = _mask(t, start)
    err = (np.asarray(wind) - np.asarray(truth))[keep]
    out = {"coverage_2sigma": coverage_2sigma(err, np.asarray(std)[keep])}
    out["mean_nees"] = None if cov is None else mean_nees(err, np.asarray(cov)[keep])
    out["nees_band_95_one_run"] = list(nees_band(1))
    return out


def turbulence_psd(t, wind, truth, start: float = 0.0, segment_s: float = 20.0) -> dict:
    """Welch PSDs [m^2/s^2/Hz] of estimated and true wind over t >= start: f (F,), est, true
    (F, 3); segments of `segment_s` seconds (or the whole window when shorter)."""
    keep = _mask(t, start)
    tt = np.asarray(t)[keep]
    fs = 1.0 / float(np.median(np.diff(tt)))
    nper = int(min(len(tt), max(8, round(segment_s * fs))))
    f, p_est = signal.welch(np.asarray(wind)[keep], fs=fs, nperseg=nper, axis=0)
    _, p_true = signal.welch(np.asarray(truth)[keep], fs=fs, nperseg=nper, axis=0)
    return {"f_hz": f, "est": p_est, "true": p_true}


def psd_figure(psd: dict, path: Path, title: str = "") -> Path:
    """Estimated against true turbulence PSD, one panel per component (log-log)."""
    from ..flight.figures import plt, save_figure

    fig, ax = plt.subplots(1, 3, figsize=(11, 3.4), sharey=True)
    f = psd["f_hz"]
    for i, name in enumerate(("u_g", "v_g", "w_g")):
        ax[i].loglog(f[1:], psd["true"][1:, i], "k:", lw=1.5, label="true")
        ax[i].loglog(f[1:], psd["est"][1:, i], "C0", lw=1.2, label="estimate")
        ax[i].set_title(name)
        ax[i].set_xlabel("f [Hz]")
        # major decades only: log axes' minor ticks and grid cost ~1 s per figure in layout
        ax[i].grid(alpha=0.3)
        ax[i].minorticks_off()
    ax[0].set_ylabel("PSD [m²/s²/Hz]")
    ax[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def estimate_report(est, truth, start: float, out_dir: Path) -> dict | None:
    """`estimate.json`'s "consistency" block and `estimate_psd.png` for an estimate that
    carries its posterior std (extra wind_std, optional wind_cov) of a log with the truth;
    None otherwise."""
    if truth is None:
        return None
    out = {}
    if "wind_std" in est.extra:
        out = consistency(
            est.t, est.wind, truth, est.extra["wind_std"], est.extra.get("wind_cov"), start
        )
    psd = turbulence_psd(est.t, est.wind, truth, start)
    path = psd_figure(psd, Path(out_dir) / "estimate_psd.png", f"{est.estimator.upper()}: PSD")
    out["psd_figure"] = path.name
    return out
