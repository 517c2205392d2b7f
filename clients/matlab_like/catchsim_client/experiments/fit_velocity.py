"""Training data whose phase-A velocities are the server tracker's 5-sample line fit.

The ``"dissertation"`` datasets of :func:`~catchsim_client.dataset.generate` report the
method's sensor state: the true velocity plus 40 dB-class noise (a few cm/s). The server's
tracker measures positions only and fits a least-squares line through the last 5 of them,
which lags by 2 samples and, against the dissertation's mean-square power at 40 dB and
100 Hz, has about 1 m/s of noise on x. A network trained on the first kind of velocity sees
the second kind out of distribution, so the server studies also train one on this data.
The ``"sensor"`` datasets already have these velocities and pass through unchanged.

The server's fit at a throw's first samples spans the hand resting at its wind-up pose
before the throw (the idle hand holds that pose), so the fit here runs over ``window - 1``
noisy rest samples at the wind-up pose followed by the dataset's noisy phase-A positions.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from catchsim_client.dataset import ThrowDataset
from catchsim_server.tracker.ideal import causal_slope
from catchsim_server.tracker.noise import check_power, snr_sigma

REST_STREAM = 2
"""Second word of the rest samples' SeedSequence (the dataset's noise uses 1)."""


def with_fit_velocities(ds: ThrowDataset, window: int = 5) -> ThrowDataset:
    """``ds`` with the phase-A velocities replaced by a causal line fit of its positions.

    Parameters
    ----------
    ds : ThrowDataset
        Measured phase-A positions ``phase_a[..., :3]`` (m) and truth, per-throw SNR.
    window : int
        Samples of the line fit (the server's ``camera.velocity_window``).

    Returns
    -------
    fitted : ThrowDataset
        Same throws; ``phase_a[..., 3:]`` (N, T, 3), m/s, is the fit's slope at each
        phase-A sample. The rest samples get AWGN at the throw's SNR against the power of
        its phase-A track by the dataset's own rule (``noise["power"]``; mean square for
        datasets written before it was recorded), from ``SeedSequence((seed,
        REST_STREAM))``. ``ds`` itself if its velocities already are this fit.
    """
    if ds.noise.get("velocity") == "fit" and ds.noise.get("window") == window:
        return ds
    power = check_power(str(ds.noise.get("power", "measured")))
    phase_a = ds.phase_a.copy()
    dt = 1.0 / ds.rate_hz
    for i in range(len(ds)):
        n = int(ds.phase_a_len[i])
        truth = ds.phase_a_truth[i, :n, :3]
        sigma = snr_sigma(truth, float(ds.snr_db[i]), axis=0, power=power)[0]
        rng = np.random.default_rng(np.random.SeedSequence((int(ds.seeds[i]), REST_STREAM)))
        rest = ds.wind_up[i] + sigma * rng.standard_normal((window - 1, 3))
        track = np.vstack([rest, phase_a[i, :n, :3]])
        phase_a[i, :n, 3:] = causal_slope(track, dt, window)[window - 1 :]
    return replace(ds, phase_a=phase_a, noise={**ds.noise, "phase_a_velocity": f"fit{window}"})
