"""Sensor noise that is not white: its size and correlation, estimated from a residual, and what they
do to the significance test; and coloured noise for synthetic trials.

Real encoders are low-pass filtered (their samples correlated) and drift. Two things of the noise matter:

* its size ``sd``, the floor a model can reach. The model gap is slow: a finger driven below 1 Hz, the
  gap's harmonics below F_GAP_HZ. Above F_GAP_HZ the residual is noise, so its spectrum there is the
  noise's own (Welch, median-averaged over windows so that a gap's transients do not count), and below
  F_GAP_HZ the noise spectrum is taken flat at its level just above (white noise is flat everywhere, an
  encoder's low-pass filter is flat in its pass band). A white-noise estimate from the second differences
  puts low-pass noise far below its true size (at a 5 Hz filter: 0.03 for 0.4 deg).
* its correlation, which sets how much a held-out gain can be chance: with residuals r_a, r_b of two
  models on the held-out trials and d = r_a - r_b, the gain mean(r_a^2 - r_b^2) = mean(d^2) + 2 mean(r_b d)
  varies with the noise n in r_b by 2 mean(n d), of variance (4 / N^2) sum_k c(k) S_d(k), c the noise
  autocovariance and S_d(k) = sum_i d_i d_{i+k} (within each channel's segment). c is r_b's own
  autocovariance (Bartlett-tapered, lags up to MAX_LAG_S), so slow drift enters; the variance is not
  allowed below the white value, 4 sd^2 mean(d^2) / N. White noise gives back 2 sd rms(d) / sqrt(N).
  A drift slower than the trials is indistinguishable from a model gap: it is not counted in ``sd`` and
  shows in the verdict as a gap no effect closes, never as an effect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, lfilter, welch

F_GAP_HZ = 3.0                  # below: the model gap; above: noise (the synthetic inputs reach 0.9 Hz)
WELCH_WINDOW_S = 1.28
MAX_LAG_S = 1.0                 # autocovariance lags used in the gain's variance


@dataclass(frozen=True)
class NoiseModel:
    """Sensor noise of a residual made of channel segments of ``block`` samples at ``rate_hz``."""

    sd: float            # rad
    block: int
    rate_hz: float
    high_to_low: float   # the noise spectrum's level well above F_GAP_HZ over its level just above: 1 white
    source: str = "spectrum"     # where sd comes from: "spectrum" (one residual) or "repeats" (:func:`from_repeats`)
    n_repeats: int = 0           # pairs of repeated trials it was read from

    def as_dict(self) -> dict:
        return {"sd_rad": self.sd, "spectrum_high_to_low": self.high_to_low, "white": bool(self.high_to_low > 0.5),
                "gap_band_hz": F_GAP_HZ, "source": self.source, "repeated_pairs": self.n_repeats}

    def with_repeats(self, sd: float, n_pairs: int) -> "NoiseModel":
        return NoiseModel(sd, self.block, self.rate_hz, self.high_to_low, "repeats", n_pairs)


def _same_input(a, b) -> bool:
    """Two measured trials that drive the model alike: one time base, the same commanded tensions and
    excitations (to rounding)."""
    if a.time_s.shape != b.time_s.shape or not np.allclose(a.time_s, b.time_s, rtol=0, atol=1e-9):
        return False
    for x, y in ((a.tension_N, b.tension_N), (a.excitation, b.excitation)):
        if set(x) != set(y) or not all(np.allclose(x[k], y[k], rtol=1e-9, atol=1e-12) for k in x):
            return False
    return True


def from_repeats(trials: list, outputs: list[str]) -> tuple[float, int] | None:
    """The sensor noise's SD from trials that repeat one input: the model moves alike in each, so their
    angles differ by noise alone, of whatever colour, slow drift included (which no spectrum of one trial
    tells from a slow model gap: fitting an AR(1) spectrum above F_GAP_HZ to AR(1) noise of rho 0.95 and
    0.40 deg and extrapolating it gave 0.30-1.35 deg). With pairs (a, b) of repeats: sd^2 =
    mean((a - b)^2) / 2 over the pairs' output channels. ``(sd, pairs)``, or None without a repeat."""
    pairs = [(a, b) for i, a in enumerate(trials) for b in trials[i + 1:] if _same_input(a, b)]
    squares = [np.mean((a.angle_rad[j] - b.angle_rad[j]) ** 2) for a, b in pairs for j in outputs
               if j in a.angle_rad and j in b.angle_rad]
    if not squares:
        return None
    return float(np.sqrt(np.mean(squares) / 2.0)), len(pairs)


def estimate(r: np.ndarray, block: int, rate_hz: float = 100.0) -> NoiseModel:
    """The noise of a residual ``r`` (channel segments of ``block`` samples, as :func:`..identify.residuals`
    concatenates them): see the module docstring."""
    segments = np.asarray(r, dtype=float).reshape(-1, block)
    nperseg = min(block, max(16, int(WELCH_WINDOW_S * rate_hz)))
    f, psd = welch(segments, fs=rate_hz, nperseg=nperseg, average="median", axis=1)
    psd = psd.mean(axis=0)                       # scipy corrects the median average for its bias
    df = f[1] - f[0]
    above = f >= F_GAP_HZ
    near = above & (f < 2 * F_GAP_HZ)
    if not near.any():
        return NoiseModel(0.0, block, rate_hz, 1.0)
    level = float(np.median(psd[near]))
    variance = float(psd[above].sum() * df) + level * F_GAP_HZ
    far = f >= 0.6 * (rate_hz / 2)
    high_to_low = float(np.median(psd[far]) / level) if far.any() and level > 0 else 1.0
    return NoiseModel(float(np.sqrt(max(variance, 0.0))), block, rate_hz, high_to_low)


def _autocorrelation_sums(x: np.ndarray, max_lag: int) -> np.ndarray:
    """S(k) = sum_i x_i x_{i+k} for k = 0..max_lag, summed over the rows of ``x`` (segments)."""
    n = x.shape[1]
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spectrum = np.fft.rfft(x, size, axis=1)
    return np.fft.irfft(spectrum * np.conj(spectrum), size, axis=1)[:, :max_lag + 1].sum(axis=0)


def gain_sd(noise: NoiseModel, r_b: np.ndarray, d: np.ndarray) -> float:
    """Standard deviation of the held-out gain mean(r_a^2 - r_b^2) that noise alone gives (module
    docstring), for d = r_a - r_b and the better model's residual r_b."""
    block = noise.block
    d_seg = np.asarray(d, dtype=float).reshape(-1, block)
    b_seg = np.asarray(r_b, dtype=float).reshape(-1, block)
    n_total = d_seg.size
    max_lag = min(block - 1, max(1, int(MAX_LAG_S * noise.rate_hz)))
    lags = np.arange(max_lag + 1)
    taper = 1.0 - lags / (max_lag + 1)
    c = _autocorrelation_sums(b_seg - b_seg.mean(axis=1, keepdims=True), max_lag) / b_seg.size * taper
    s_d = _autocorrelation_sums(d_seg, max_lag)
    weights = np.where(lags == 0, 1.0, 2.0)             # lags -k and +k
    correlated = 4.0 / n_total**2 * float(np.sum(weights * c * s_d))
    white = 4.0 * noise.sd**2 * float(np.mean(d_seg**2)) / n_total
    return float(np.sqrt(max(correlated, white)))


def colored(rng: np.random.Generator, n: int, sd: float, rate_hz: float, cutoff_hz: float | None = None,
            drift_sd: float = 0.0, drift_hz: float = 0.05, ar1_rho: float | None = None) -> np.ndarray:
    """Sensor noise for a synthetic trial: white Gaussian of SD ``sd``, low-pass filtered at
    ``cutoff_hz`` (2nd-order Butterworth, rescaled to SD ``sd``: an encoder's filter) or made an AR(1)
    process x_k = rho x_(k-1) + e_k with ``ar1_rho`` (slow noise: rho = 0.95 at 100 Hz has its corner
    near 0.8 Hz; rescaled to SD ``sd``), plus a slow drift of SD ``drift_sd`` (a random walk low-passed
    at ``drift_hz``, rescaled)."""
    noise = rng.normal(0.0, 1.0, n)
    if cutoff_hz is not None:
        b, a = butter(2, cutoff_hz / (rate_hz / 2))
        noise = lfilter(b, a, noise)
    elif ar1_rho is not None:
        noise = lfilter([1.0], [1.0, -ar1_rho], noise)
    noise = sd * noise / max(float(np.std(noise)), 1e-300) if sd > 0 else np.zeros(n)
    if drift_sd > 0:
        walk = np.cumsum(rng.normal(0.0, 1.0, n))
        b, a = butter(1, drift_hz / (rate_hz / 2))
        walk = lfilter(b, a, walk - walk.mean())
        walk -= walk.mean()
        noise = noise + drift_sd * walk / max(float(np.std(walk)), 1e-300)
    return noise
