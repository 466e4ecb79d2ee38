"""Uncertainty of a least-squares fit: the covariance (classical or robust to coloured
residuals), identifiability, and residual whiteness. Plain numpy on the host: these run once
per fit, on the Jacobian and residuals at the optimum.

The estimator minimises `½‖r(θ)‖²`. Its covariance is the sandwich `H⁻¹ S H⁻¹` with
`H = JᵀJ` and `S` the covariance of the score `Jᵀr`:

- `"classical"`: white residuals of one variance, `S = s² H`, so `s² H⁻¹`;
- `"hac"`: the score is a sum over time samples, `Jᵀr = Σ_t g_t` with `g_t` the sample's
  rows of `J` weighted by its residuals (all channels of one sample together, so that
  correlation between channels counts too), and `S` is the Newey–West (Bartlett kernel)
  estimate of its long-run covariance, `Σ_l w_l Γ_l` over the lags `|l| < S_T`, with the
  bandwidth `S_T` chosen from the data by Andrews' (1991) AR(1) plug-in rule. Residuals of a
  band-limited (frequency-domain) fit are nearly uncorrelated between frequency bins, so
  there only the lag-0 term is kept (a heteroscedasticity-robust sandwich). Runs are
  independent: their `S` add.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["WHITENESS_LEVEL", "Covariance", "covariance", "whiteness", "newey_west_bandwidth"]


# Ljung–Box p-value below which a residual series counts as not white.
WHITENESS_LEVEL = 0.01


@dataclass(frozen=True)
class Covariance:
    """The covariance of a fit in physical units, with what it was computed from.

    - `matrix`: `(P, P)`; rows and columns of parameters the data cannot separate are
      infinite on the diagonal.
    - `std`: standard errors; `classical_std`: the white-residual ones, for comparison.
    - `weak`: the singular directions below the identifiability threshold, rows of `vt`.
    - `bandwidths`: the HAC bandwidth per run (samples), `None` for classical.
    """

    matrix: np.ndarray
    std: np.ndarray
    classical_std: np.ndarray
    vt: np.ndarray
    weak: np.ndarray
    bandwidths: list[float] | None


def newey_west_bandwidth(scores: np.ndarray) -> float:
    """Andrews' (1991) AR(1) plug-in bandwidth for the Bartlett kernel, `(n, P)` scores.

    Each score component is fitted as an AR(1) `g_t = ρ g_{t−1} + e_t`; the bandwidth is
    `1.1447 (α̂(1) n)^{1/3}` with `α̂(1) = Σ 4ρ²σ⁴/((1−ρ)⁶(1+ρ)²) / Σ σ⁴/(1−ρ)⁴`. `ρ` is capped
    at 0.97: a unit-root-like score would otherwise give a bandwidth of the record's length."""
    n = scores.shape[0]
    if n < 3:
        return 1.0
    x, y = scores[:-1], scores[1:]
    denom = np.sum(x * x, axis=0)
    rho = np.where(denom > 0, np.sum(x * y, axis=0) / np.where(denom > 0, denom, 1.0), 0.0)
    rho = np.clip(rho, -0.97, 0.97)
    sigma2 = np.mean((y - rho * x) ** 2, axis=0)
    num = np.sum(4 * rho**2 * sigma2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2))
    den = np.sum(sigma2**2 / (1 - rho) ** 4)
    if not den > 0:
        return 1.0
    return float(np.clip(1.1447 * (num / den * n) ** (1.0 / 3.0), 1.0, n - 1))


def _long_run_covariance(scores: np.ndarray, bandwidth: float) -> np.ndarray:
    """`Σ_{|l| < S} (1 − |l|/S) Γ_l` of `(n, P)` scores (Bartlett weights), the lagged
    products `Γ_l = Σ_t g_t g_{t+l}ᵀ` for all lags at once from one FFT per component."""
    n, p = scores.shape
    max_lag = int(np.ceil(bandwidth)) - 1
    if max_lag <= 0:
        return scores.T @ scores
    size = 1 << int(np.ceil(np.log2(n + max_lag + 1)))
    spec = np.fft.rfft(scores, n=size, axis=0)
    # gamma[l, a, b] = Σ_t g_{t+l, a} g_{t, b}
    cross = np.fft.irfft(spec[:, :, None] * np.conj(spec[:, None, :]), n=size, axis=0)
    lags = np.arange(1, max_lag + 1)
    weights = 1.0 - lags / bandwidth
    gamma0 = scores.T @ scores
    lagged = np.einsum("l,lab->ab", weights, cross[1 : max_lag + 1])
    return gamma0 + lagged + lagged.T


def covariance(
    jacobian: np.ndarray,
    residuals: np.ndarray,
    estimate: np.ndarray,
    blocks: Sequence[tuple[int, int, bool]],
    *,
    method: str,
    n_nuisance: int,
    threshold: float,
) -> Covariance:
    """The covariance of the parameters at the optimum.

    - `jacobian`, `residuals`: `∂r/∂p` in physical units and `r`, with any eliminated
      nuisance parameters (initial states) projected out already.
    - `blocks`: per run, `(n_rows, n_channels, frequency_domain)` of its residual block,
      rows ordered by sample then channel (a frequency-domain block: real parts of all bins,
      then imaginary parts).
    - `method`: `"hac"` or `"classical"`.
    - `n_nuisance`: the number of eliminated parameters (for the degrees of freedom).
    - `threshold`: relative singular value below which a direction is not identifiable.
    """
    if method not in ("hac", "classical"):
        raise ValueError(f"covariance must be 'hac' or 'classical', got {method!r}")
    n_res, n_par = jacobian.shape
    dof = max(n_res - n_par - n_nuisance, 1)
    s2 = float(residuals @ residuals) / dof
    # Columns scaled to log-parameters: a well-conditioned SVD and a scale-free threshold.
    scale = np.where(estimate != 0, np.abs(estimate), 1.0)
    j_scaled = jacobian * scale
    _, sv, vt = np.linalg.svd(j_scaled, full_matrices=False)
    weak = sv < threshold * sv[0]
    inv_sv2 = np.where(weak, 0.0, 1.0 / np.where(sv > 0, sv, 1.0) ** 2)
    h_inv = (vt.T * inv_sv2) @ vt
    classical = h_inv * s2
    bandwidths = None
    if method == "classical":
        cov_scaled = classical
    else:
        meat = np.zeros((n_par, n_par))
        bandwidths, start = [], 0
        for n_rows, n_channels, frequency_domain in blocks:
            rows = slice(start, start + n_rows)
            start += n_rows
            contrib = j_scaled[rows] * residuals[rows, None]
            if frequency_domain:
                # Real and imaginary part of one bin, all channels: one score per bin.
                scores = contrib.reshape(2, -1, n_channels, n_par).sum(axis=(0, 2))
                bandwidth = 1.0
            else:
                scores = contrib.reshape(-1, n_channels, n_par).sum(axis=1)
                bandwidth = newey_west_bandwidth(scores)
            bandwidths.append(bandwidth)
            meat += _long_run_covariance(scores, bandwidth)
        # The same small-sample correction as s²: ‖r‖² / (N − P − n_nuisance) per residual.
        cov_scaled = h_inv @ meat @ h_inv * (n_res / dof)
    cov = cov_scaled * np.outer(scale, scale)
    classical = classical * np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    classical_std = np.sqrt(np.clip(np.diag(classical), 0.0, None))
    for i in np.nonzero(weak)[0]:
        # Parameters in a weak direction have no finite standard error.
        involved = np.abs(vt[i]) > 1e-3
        std = np.where(involved, np.inf, std)
        classical_std = np.where(involved, np.inf, classical_std)
    return Covariance(cov, std, classical_std, vt, weak, bandwidths)


def whiteness(residuals: np.ndarray, max_lag: int | None = None) -> dict:
    """Lag-1 autocorrelation and the Ljung–Box test of one residual series.

    `Q = n(n+2) Σ_{k=1}^{h} ρ_k²/(n−k)` over `h = min(20, n // 5)` lags is χ²(h) for white
    residuals; a small p-value says they are not white (so intervals that assume they are
    would be too narrow). Returns `{"lag1_autocorrelation", "ljung_box_q", "ljung_box_lags",
    "ljung_box_p"}`."""
    from jax.scipy.special import gammaincc

    x = np.asarray(residuals, dtype=float)
    x = x - x.mean()
    n = x.size
    h = int(max_lag if max_lag is not None else max(1, min(20, n // 5)))
    denom = float(x @ x)
    if n < 3 or denom == 0:
        return {"lag1_autocorrelation": float("nan"), "ljung_box_q": float("nan"),
                "ljung_box_lags": h, "ljung_box_p": float("nan")}  # fmt: skip
    rho = np.array([float(x[k:] @ x[:-k]) / denom for k in range(1, h + 1)])
    q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, h + 1))))
    p_value = float(gammaincc(0.5 * h, 0.5 * q))
    return {"lag1_autocorrelation": float(rho[0]), "ljung_box_q": q, "ljung_box_lags": h,
            "ljung_box_p": p_value}  # fmt: skip
