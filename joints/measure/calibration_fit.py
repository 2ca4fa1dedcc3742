"""Calibration from any proof-mass excitation: a time-domain joint fit of gains and delays.

The spectral estimator of :mod:`joints.measure.calibration` compares the channels bin by bin
where they are coherent; a multisine of three tones, a sine sweep or stepped sines leave it
few coherent bins and it fails, or worse, succeeds with a wrong answer.  Here the physics is
compared sample by sample, so the spectrum of the drive does not matter as long as it holds
more than one frequency.

Model.  A measured channel is ``m_c(t) = g_c s_c(t - tau_c) + noise``; its correction is
``c_hat(t) = m_c(t + tau_c) / g_c`` (:func:`joints.measure.calibration.shift`, windowed sinc).
The reference channel (``x`` when recorded: the LVDT) has ``g = 1``, ``tau = 0``.  On the
proof mass ``M0`` (on a support ``k_s``, ``c_s``, estimated unless ``support=False``) the
corrected channels obey, whichever are recorded,

    ``e_xv = D x_hat - v_hat``,   ``e_va = D v_hat - a_hat`` (or ``D^2 x_hat - a_hat``),
    ``e_F  = F_hat - M0 a* - c_s v* - k_s x*``

(``a*``, ``v*``, ``x*`` the best available of each: measured, else derived), each up to a
cubic polynomial in time (an accelerometer's drift, offsets).  ``D`` is exact: every channel
is first low-passed by the same zero-phase weight on its even extension (a DCT; 1 up to
``1.1 f_hi``, raised cosine to 0 at ``1.3 f_hi``, ``f_hi`` the top of the measured content),
which removes the noise above the content and leaves the relations intact (a filter common
to every channel commutes with delays, gains and derivatives), and a band-limited even
extension is differentiated exactly by its DCT -> DST.  The ends, where the extension and the
shifts differ from the true signals, are left out (``8 / f_hi`` plus the shift margin).

Fit.  Weighted nonlinear least squares (``scipy.optimize.least_squares``) of all residuals
at once over the log gains, delays and support: each residual is divided by its noise
standard deviation predicted from the channels' white noise floors (measured on the raw
spectra above the content, :func:`joints.measure.differentiators.channel_band`), so the
reduced chi-square ``mean((e / sigma)^2)`` is near 1 when a pure gain and delay explain the
channels within their noise, and far above flags unmodelled dynamics (a frequency-dependent
delay, a nonlinear sensor, a support that is not a spring and a dashpot).  Starting delays
come from a scan of each comparison over +- :data:`MAX_DELAY`.

Uncertainties.  The residuals are band-limited, so neighbouring samples correlate and the
textbook ``(J^T J)^-1`` is too small; the covariance is the batch-means sandwich
``(J^T J)^-1 (sum_b g_b g_b^T) (J^T J)^-1`` over :data:`BLOCKS` contiguous blocks
(``g_b = J_b^T r_b``), which measures the residuals' own correlation and level, and never
less than the textbook formula scaled by the reduced chi-square.

Quality gates.  A drive of one frequency cannot tell a delay from a phase of the sensor
(``tau`` and a phase ``phi`` both turn the signal by ``w tau`` at the one ``w``): the relative
spread of the drive's frequencies (``sqrt(1 - <w>^2 / <w^2>)`` over its power spectrum) must
reach :data:`MIN_SPREAD`, else the calibration is refused; a delay whose standard error
exceeds :data:`MAX_DELAY_STD_PERIODS` of the top period is refused too.  A reduced chi-square
above :data:`CHI2_WARN` is reported in ``warnings``.

Measured (see tests/test_calibration_fit.py): rig chains (``paper_instruments``, delays to
0.5 ms, Bessel 1 kHz filters, 0.5 % noise), 4 s at 2 and 5 kHz of a proof mass under a
multisine (23-150 Hz), a sweep (10-200 Hz) and stepped sines (20-200 Hz): delays within
1.5 us over seeds 1-3.  Drives confined to 2-7 Hz (multisine, sweep) or stepped sines of
5-20 Hz: errors up to 6.5 us with reported standard errors of 1-8 us (z within +-1.6 but
one -2.9 over 36 delays): a delay turns the phase by ``w tau``, 4.4e-5 rad for 1 us at
7 Hz, which 0.5 % noise over 4 s cannot resolve better; the reported uncertainty says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError, NumericalError
from joints.io.record import Record

Array = NDArray[np.float64]

#: delays searched for the start of the fit [s]
MAX_DELAY = 2e-3
#: contiguous blocks of the batch-means covariance
BLOCKS = 20
#: least relative spread of the drive's frequencies (a single sine has about 0)
MIN_SPREAD = 0.02
#: a delay standard error above this fraction of the top period is "undetermined"
MAX_DELAY_STD_PERIODS = 0.05
#: reduced chi-square above this is reported as a warning
CHI2_WARN = 3.0
#: degree of the polynomial nuisance (drift, offset) in each comparison
POLY_DEGREE = 3


@dataclass(frozen=True)
class TimeFit:
    """What :func:`fit_time_domain` found.

    Attributes
    ----------
    names : list of str        channels, record order
    gain, delay : dict         per channel (reference: 1 and 0)
    gain_std, delay_std : dict
    support_k, support_c, support_k_std, support_c_std : float  [N/m, N s/m]
    chi2_red : float
    band : (float, float)  [Hz]   content band used
    spread : float             relative frequency spread of the drive
    equations : dict           per comparison: samples, rms of the normalised residual
    warnings : tuple of str
    """

    names: list[str]
    gain: dict[str, float]
    delay: dict[str, float]
    gain_std: dict[str, float]
    delay_std: dict[str, float]
    support_k: float
    support_c: float
    support_k_std: float
    support_c_std: float
    chi2_red: float
    band: tuple[float, float]
    spread: float
    equations: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    formal_delay_std: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _Operators:
    """The common low-pass and the derivative, both local, centred (zero-phase) filters."""

    lowpass: Array      # symmetric taps
    deriv: Any          # Stencil or FirDifferentiator
    dt: float

    @property
    def margin(self) -> int:
        half_d = getattr(self.deriv, "half_length", None)
        if half_d is None:
            half_d = self.deriv.window // 2
        return self.lowpass.size // 2 + 2 * half_d

    def low(self, y: Array) -> Array:
        from scipy.signal import oaconvolve

        return oaconvolve(y, self.lowpass, mode="same")

    def d(self, y: Array) -> Array:
        from joints.measure.channels import _savgol_apply

        if hasattr(self.deriv, "apply"):
            return self.deriv.apply(y, self.dt)
        st = self.deriv
        return _savgol_apply(y, st.window, st.polyorder, 1, self.dt)

    def response(self, f: Array) -> tuple[Array, Array]:
        """|low-pass|, and |derivative| [1/s] at ``f`` [Hz]."""
        m = self.lowpass.size // 2
        k = np.arange(-m, m + 1) * self.dt
        lp = np.abs(np.cos(np.outer(2 * np.pi * f, k)) @ self.lowpass)
        if hasattr(self.deriv, "response"):
            r = self.deriv.response(f, self.dt)
        else:
            from joints.measure.calibration import _response

            st = self.deriv
            r = _response(st.window, st.polyorder, 1, self.dt, 2 * np.pi * np.maximum(f, 1e-9))
        return lp, np.abs(r) * 2 * np.pi * f


def _operators(dt: float, f_hi: float) -> _Operators:
    """A Kaiser windowed-sinc low-pass (flat to ``1.1 f_hi``, stop from ``1.5 f_hi``) and a
    derivative accurate to 1e-5 (Savitzky-Golay) or 1e-4 (FIR) up to ``1.1 f_hi``."""
    from joints.measure.channels import savgol_design
    from joints.measure.differentiators import FIR_MAX_FRACTION, fir_design

    nyq = 0.5 / dt
    fp, fstop = 1.1 * f_hi, min(1.5 * f_hi, 0.98 * nyq)
    if fstop <= fp:
        lp = np.array([1.0])
    else:
        from scipy.signal import firwin, kaiserord

        numtaps, beta = kaiserord(100.0, (fstop - fp) / nyq)  # 100 dB stopband
        numtaps |= 1
        lp = firwin(numtaps, 0.5 * (fp + fstop), window=("kaiser", beta), fs=1.0 / dt)
    f_d = min(fp, FIR_MAX_FRACTION * nyq)
    try:
        der: Any = savgol_design(dt, f_d, 1, 1e-5)
    except InputError:
        der = fir_design(dt, f_d, 1, 1e-4)
    return _Operators(lowpass=np.asarray(lp, dtype=float), deriv=der, dt=dt)


def _spread(y: Array, dt: float, band: tuple[float, float]) -> tuple[float, float]:
    """Relative frequency spread ``sqrt(1 - <w>^2/<w^2>)`` of ``y``'s power in ``band``, and
    the power-weighted mean frequency [Hz]."""
    from scipy import fft as sfft

    n = y.size
    win = np.hanning(n)
    nfft = sfft.next_fast_len(n, real=True)   # zero padding: a finer grid of one spectrum
    p = np.abs(sfft.rfft((y - y.mean()) * win, nfft)) ** 2
    f = np.fft.rfftfreq(nfft, dt)
    sel = (f >= band[0]) & (f <= band[1]) & (f > 0)
    p, f = p[sel], f[sel]
    if p.sum() <= 0:
        return 0.0, 0.0
    m1 = float(np.sum(f * p) / p.sum())
    m2 = float(np.sum(f * f * p) / p.sum())
    return math.sqrt(max(0.0, 1.0 - m1 * m1 / m2)), m1


def fit_time_domain(cal_record: Record, proof_mass: float, *, reference: str,
                    support: bool = True, band: tuple[float, float] | None = None,
                    blocks: int = BLOCKS) -> TimeFit:
    """Gains, delays and support of a proof-mass record by a time-domain fit (module docs).

    Parameters
    ----------
    cal_record : Record   the proof-mass record (force and at least one motion channel)
    proof_mass : float  [kg]
    reference : str   the channel of gain 1 and delay 0
    support : bool   estimate a support stiffness and damping
    band : (float, float) or None  [Hz]   content band (None: estimated from the spectra)
    blocks : int   blocks of the batch-means covariance

    Raises
    ------
    InputError   when the record cannot determine the delays (one frequency; say why)
    NumericalError   when the fit does not converge
    """
    from scipy.optimize import least_squares

    from joints.measure.calibration import shift, shift_margin
    from joints.measure.channels import uniform_dt
    from joints.measure.differentiators import channel_band

    src = cal_record.source
    dt = uniform_dt(cal_record.t, src)
    fs = 1.0 / dt
    names = [c for c in ("x", "v", "a", "force") if getattr(cal_record, c) is not None]
    raw = {c: np.asarray(getattr(cal_record, c), dtype=float) for c in names}
    n = cal_record.n
    floors = {}
    edges = {}
    for c in names:
        edge, fl, _, _ = channel_band(raw[c], dt)
        floors[c], edges[c] = fl, edge
    if band is None:
        f_hi = min(max(edges.values()), 0.4 * fs)
        f_lo = 0.0
    else:
        f_lo, f_hi = float(band[0]), min(float(band[1]), 0.4 * fs)
    if not f_hi > 0:
        raise InputError(f"{src}: no content above the noise floor in any channel; the proof "
                         "mass does not move")
    ops = _operators(dt, f_hi)
    # the drive: the force, else the acceleration-like channel
    drive = raw["force"] if "force" in raw else raw[names[-1]]
    spread, f_mean = _spread(drive, dt, (max(f_lo, 0.5 / (n * dt)), f_hi))
    if spread < MIN_SPREAD:
        raise InputError(
            f"calibration record {src}: delays undetermined: the proof mass was driven at one "
            f"frequency (about {f_mean:.4g} Hz; relative spread of the drive's frequencies "
            f"{spread:.2g}, needs >= {MIN_SPREAD:g}); at one frequency a channel's delay cannot "
            "be told from a phase of its sensor, for any channel.  Drive at least two "
            "frequencies (random, multisine, sine sweep or stepped sines)")
    low = {c: ops.low(raw[c]) for c in names}
    der = {c: ops.d(low[c]) for c in names if c in ("x", "v")}
    # second derivatives where a channel two steps away is compared
    dd = {"x": ops.d(der["x"])} if "x" in names else {}
    margin = ops.margin + shift_margin(MAX_DELAY, dt)
    if n <= 2 * margin + 10 * blocks:
        raise InputError(f"calibration record {src}: {n} samples are too few for a band "
                         f"top of {f_hi:.4g} Hz ({margin} samples are lost at each end)")
    sl = slice(margin, n - margin)
    m_used = n - 2 * margin
    s_basis = np.polynomial.legendre.legvander(np.linspace(-1, 1, m_used), POLY_DEGREE)
    q_basis, _ = np.linalg.qr(s_basis)

    def proj(r: Array) -> Array:
        return r - q_basis @ (q_basis.T @ r)

    ref = reference
    free = [c for c in names if c != ref]
    has_support = support and "force" in names and ("x" in names or "v" in names)
    m0 = float(proof_mass)
    # noise of each comparison (white floors, through the common low-pass and the derivative)
    fgrid = np.linspace(0, 0.5 * fs, 2000)
    wl, wd = ops.response(fgrid)

    def var(terms: Sequence[tuple[str, int, float]]) -> float:
        tot = 0.0
        for c, d, coef in terms:
            tot += coef ** 2 * floors[c] * float(np.trapezoid(wl ** 2 * wd ** (2 * d), fgrid))
        return tot

    eqs: list[tuple[str, Any]] = []
    if "x" in names and "v" in names:
        eqs.append(("v/x", var([("x", 1, 1.0), ("v", 0, 1.0)])))
    if "v" in names and "a" in names:
        eqs.append(("a/v", var([("v", 1, 1.0), ("a", 0, 1.0)])))
    elif "x" in names and "a" in names:
        eqs.append(("a/x", var([("x", 2, 1.0), ("a", 0, 1.0)])))
    if "force" in names:
        acc = ("a", 0) if "a" in names else (("v", 1) if "v" in names else ("x", 2))
        eqs.append(("force", var([("force", 0, 1.0), (acc[0], acc[1], m0)])))
    if not eqs:
        raise InputError(f"calibration record {src}: channels {names} give no comparison")
    sig = {e: math.sqrt(max(v, 1e-300)) for e, v in eqs}

    npar = 2 * len(free) + (2 if has_support else 0)

    def unpack(theta: Array) -> tuple[dict[str, float], dict[str, float], float, float]:
        lg = {c: 0.0 for c in names}
        tau = {c: 0.0 for c in names}
        for i, c in enumerate(free):
            lg[c] = float(theta[i])
            tau[c] = float(theta[len(free) + i]) * dt
        k_s = float(theta[2 * len(free)]) * m0 * (2 * np.pi * max(f_hi / 50, 0.1)) ** 2 \
            if has_support else 0.0
        c_s = float(theta[2 * len(free) + 1]) * m0 * 2 * np.pi * max(f_hi / 50, 0.1) \
            if has_support else 0.0
        return lg, tau, k_s, c_s

    def corrected(sigs: dict[str, Array], c: str, lg: dict[str, float],
                  tau: dict[str, float]) -> Array:
        y = sigs[c]
        if tau[c] != 0.0:
            y = shift(y, -tau[c], dt)
        return y[sl] * math.exp(-lg[c])

    def residuals(theta: Array, parts: bool = False) -> Any:
        # Each comparison is scaled by the gain of its noisiest term (the differentiated
        # channel; in the force balance, the acceleration's), so that this term's noise
        # enters at a fixed level: otherwise raising that gain would shrink the noise and the
        # fit would buy a lower residual with a biased gain (errors in variables: 2 % on a
        # stepped-sine record at 0.5 % noise, measured).
        lg, tau, k_s, c_s = unpack(theta)
        out = []
        for e, _ in eqs:
            if e == "v/x":
                r = corrected(der, "x", lg, tau) - corrected(low, "v", lg, tau)
                r = r * math.exp(lg["x"])
            elif e == "a/v":
                r = corrected(der, "v", lg, tau) - corrected(low, "a", lg, tau)
                r = r * math.exp(lg["v"])
            elif e == "a/x":
                r = corrected(dd, "x", lg, tau) - corrected(low, "a", lg, tau)
                r = r * math.exp(lg["x"])
            else:
                if "a" in names:
                    acc, scale = corrected(low, "a", lg, tau), lg["a"]
                elif "v" in names:
                    acc, scale = corrected(der, "v", lg, tau), lg["v"]
                else:
                    acc, scale = corrected(dd, "x", lg, tau), lg["x"]
                r = corrected(low, "force", lg, tau) - m0 * acc
                if has_support:
                    if "x" in names:
                        r = r - k_s * corrected(low, "x", lg, tau)
                    if "v" in names:
                        r = r - c_s * corrected(low, "v", lg, tau)
                    elif "x" in names:
                        r = r - c_s * corrected(der, "x", lg, tau)
                r = r * math.exp(scale)
            out.append(proj(r) / sig[e])
        return out if parts else np.concatenate(out)

    # start: gains from the rms ratios (signs from the correlation), delays by a scan
    theta0 = np.zeros(npar)
    lg0, tau0 = {c: 0.0 for c in names}, {c: 0.0 for c in names}

    def rms(y: Array) -> float:
        return float(np.sqrt(np.mean(proj(y[sl]) ** 2)))

    # the quantity each channel measures, as an acceleration-like signal for the ratio
    like = {}
    for c in names:
        if c == "a":
            like[c] = low["a"]
        elif c == "force":
            like[c] = low["force"] / m0
        elif c == "v":
            like[c] = der["v"]
        else:
            like[c] = dd["x"]
    sign = {c: 1.0 for c in names}
    for c in free:
        corr = float(np.dot(proj(like[c][sl]), proj(like[ref][sl])))
        sign[c] = 1.0 if corr >= 0 else -1.0
        lg0[c] = math.log(max(rms(like[c]), 1e-300) / max(rms(like[ref]), 1e-300))
        # a delay scan against the reference, on the acceleration-like signals
        step = 0.05 / f_hi
        grid = np.arange(-MAX_DELAY, MAX_DELAY + step / 2, step)
        yr = proj(like[ref][sl])
        costs = []
        for tv in grid:
            yc = proj(shift(like[c], -tv, dt)[sl]) * sign[c] * math.exp(-lg0[c])
            costs.append(float(np.sum((yc - yr) ** 2)))
        tau0[c] = float(grid[int(np.argmin(costs))])
    for c in names:
        if sign[c] < 0:
            for store in (low, der, dd):
                if c in store:
                    store[c] = -store[c]
    for i, c in enumerate(free):
        theta0[i] = lg0[c]
        theta0[len(free) + i] = tau0[c] / dt
    sol = least_squares(residuals, theta0, method="lm", x_scale="jac", diff_step=1e-6)
    if not sol.success:
        raise NumericalError(f"calibration record {src}: the time-domain fit did not converge "
                             f"({sol.message})")
    r = sol.fun
    J = sol.jac
    m_eq = len(eqs)
    chi2 = float(np.mean(r ** 2))
    A = J.T @ J
    try:
        Ainv = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise InputError(f"calibration record {src}: delays undetermined: the fit is singular "
                         "(the channels' comparisons do not separate gains, delays and the "
                         "support)") from None
    # batch means over contiguous time blocks, the same block of every comparison together
    cuts = np.linspace(0, m_used, blocks + 1).astype(int)
    scores = []
    for b0, b1 in zip(cuts[:-1], cuts[1:], strict=True):
        idx = np.concatenate([np.arange(b0, b1) + q * m_used for q in range(m_eq)])
        scores.append(J[idx].T @ r[idx])
    g = np.array(scores)
    g -= g.mean(axis=0)
    meat = g.T @ g * blocks / (blocks - 1)
    cov_b = Ainv @ meat @ Ainv
    cov_f = Ainv * max(chi2, 1.0)
    sd = np.sqrt(np.maximum(np.diag(cov_b), np.diag(cov_f)))
    lg, tau, k_s, c_s = unpack(sol.x)
    ks_unit = m0 * (2 * np.pi * max(f_hi / 50, 0.1)) ** 2
    cs_unit = m0 * 2 * np.pi * max(f_hi / 50, 0.1)
    gain, delay, gstd, dstd, formal = {}, {}, {}, {}, {}
    for c in names:
        if c == ref:
            gain[c], delay[c], gstd[c], dstd[c] = 1.0, 0.0, 0.0, 0.0
            continue
        i = free.index(c)
        gain[c] = sign[c] * math.exp(lg[c])
        gstd[c] = abs(gain[c]) * float(sd[i])
        delay[c] = tau[c]
        dstd[c] = float(sd[len(free) + i]) * dt
        formal[c] = float(math.sqrt(max(Ainv[len(free) + i, len(free) + i], 0.0))) * dt
    bad = [c for c in free if not dstd[c] <= MAX_DELAY_STD_PERIODS / f_hi]
    if bad:
        raise InputError(
            f"calibration record {src}: delays undetermined for {', '.join(bad)}: standard "
            f"error {', '.join(f'{dstd[c] * 1e6:.3g} us' for c in bad)}, more than "
            f"{MAX_DELAY_STD_PERIODS:g} of the {1e3 / f_hi:.3g} ms period at the top of the "
            f"content ({f_hi:.4g} Hz); drive the proof mass harder or over a wider band")
    warnings = []
    if chi2 > CHI2_WARN:
        warnings.append(f"calibration record {src}: reduced chi-square {chi2:.3g} (far above "
                        "1): gains and delays do not explain the channels within their noise "
                        "(a frequency-dependent delay, a nonlinear sensor or support?)")
    parts = residuals(sol.x, parts=True)
    equations = {e: {"samples": int(m_used), "rms_residual": float(np.sqrt(np.mean(p ** 2))),
                     "noise_std": sig[e]} for (e, _), p in zip(eqs, parts, strict=True)}
    nf = len(free)
    return TimeFit(names=names, gain=gain, delay=delay, gain_std=gstd, delay_std=dstd,
                   support_k=k_s, support_c=c_s,
                   support_k_std=float(sd[2 * nf]) * ks_unit if has_support else 0.0,
                   support_c_std=float(sd[2 * nf + 1]) * cs_unit if has_support else 0.0,
                   chi2_red=chi2, band=(f_lo, f_hi), spread=spread, equations=equations,
                   warnings=tuple(warnings), formal_delay_std=formal)
