"""How well the sensor noise's size is read, by colour and estimator, on pure noise and on noise under a
slow model gap (three 10 s channels at 100 Hz, 0.40 deg of noise, ten seeds; median and 10th-90th
percentile, deg):

* ``spectrum``: the workflow's one-trial estimate (:func:`fingerexo_cli.workflows.diagnose.noise.estimate`:
  the residual's spectrum above 3 Hz, taken flat below);
* ``ar1``: an AR(1) spectrum fitted above 3 Hz (log least squares) and extrapolated below;
* ``ar1 capped``: the same, capped below 3 Hz by the residual's own spectrum;
* ``repeats``: two trials of one input (:func:`~fingerexo_cli.workflows.diagnose.noise.from_repeats`, here
  two noise draws on the same signal).

    python benchmarks/bench_noise.py

Slow noise (AR(1), rho = 0.95: a corner near 0.8 Hz) is where one trial cannot tell noise from a slow gap;
repeated trials can.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter, welch

from fingerexo_cli.io.measured import MeasuredTrial
from fingerexo_cli.workflows.diagnose.noise import F_GAP_HZ, colored, estimate, from_repeats

RATE_HZ = 100.0
N = 1000
SD = np.deg2rad(0.4)
SEEDS = range(10)


def _noise(kind: str, rng: np.random.Generator, n: int) -> np.ndarray:
    if kind.startswith("white"):
        return SD * rng.normal(size=n)
    if kind.startswith("low-pass 5 Hz"):
        return colored(rng, n, SD, RATE_HZ, 5.0)
    x = lfilter([1.0], [1.0, -0.95], rng.normal(size=n))
    x = SD * x / x.std()
    if "drift" in kind:
        x = x + colored(rng, n, 0.0, RATE_HZ, None, np.deg2rad(0.2))
    return x


def _ar1(r: np.ndarray, capped: bool) -> float:
    seg = r.reshape(-1, N)
    f, psd = welch(seg, fs=RATE_HZ, nperseg=128, average="median", axis=1)
    psd = psd.mean(axis=0)
    df, above, w = f[1] - f[0], f >= F_GAP_HZ, 2 * np.pi * f / RATE_HZ

    def spectrum(p):
        return np.exp(p[0]) / (1 - 2 * p[1] * np.cos(w) + p[1] ** 2)

    fit = least_squares(lambda p: np.log(spectrum(p)[above]) - np.log(psd[above]),
                        [np.log(0.1 * np.median(psd[above])), 0.5], bounds=([-80, 0.0], [0, 0.99]))
    low = spectrum(fit.x)
    if capped:
        low = np.minimum(low, psd)
    below = (f < F_GAP_HZ) & (f > 0)
    return float(np.sqrt(psd[above].sum() * df + low[below].sum() * df + low[0] * df / 2))


def _trial(q: np.ndarray) -> MeasuredTrial:
    t = np.arange(len(q)) / RATE_HZ
    return MeasuredTrial(path=None, time_s=t, tension_N={"TFD": np.ones_like(t)}, excitation={}, angle_rad={"q": q})


def main() -> None:
    kinds = ["white", "low-pass 5 Hz", "AR(1) 0.95", "AR(1) 0.95 + 0.2 deg drift", "white + gap",
             "low-pass 5 Hz + gap", "AR(1) 0.95 + gap"]
    print(f"noise SD read from {len(SEEDS)} seeds (deg; median [10th, 90th percentile])")
    print(f"{'noise':28s} {'true':>6s} {'spectrum':>22s} {'ar1':>22s} {'ar1 capped':>22s} {'repeats':>22s}")
    for kind in kinds:
        values: dict[str, list[float]] = {k: [] for k in ("true", "spectrum", "ar1", "ar1 capped", "repeats")}
        for seed in SEEDS:
            rng = np.random.default_rng(seed)
            gap = np.zeros(3 * N)
            if "gap" in kind:
                gap = np.deg2rad(0.5) * np.sin(2 * np.pi * 0.9 * np.arange(3 * N) / RATE_HZ)
            a, b = _noise(kind, rng, 3 * N), _noise(kind, rng, 3 * N)
            values["true"].append(float(np.std(a)))
            values["spectrum"].append(estimate(gap + a, N, RATE_HZ).sd)
            values["ar1"].append(_ar1(gap + a, capped=False))
            values["ar1 capped"].append(_ar1(gap + a, capped=True))
            values["repeats"].append(from_repeats([_trial(gap + a), _trial(gap + b)], ["q"])[0])
        cells = []
        for key in ("spectrum", "ar1", "ar1 capped", "repeats"):
            deg = np.rad2deg(values[key])
            lo, mid, hi = np.percentile(deg, [10, 50, 90])
            cells.append(f"{mid:6.3f} [{lo:5.3f}, {hi:5.3f}]")
        print(f"{kind:28s} {np.rad2deg(np.median(values['true'])):6.3f} " + " ".join(f"{c:>22s}" for c in cells))


if __name__ == "__main__":
    main()
