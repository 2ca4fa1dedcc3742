"""A model scored against a record: simulated with the measured force, RMSE and NRMSE per channel.

Three ways to compare (``forcestate score``):

* from the measured start (default): the simulation starts at the record's first sample,
  from its measured ``x`` and ``v`` (``v`` derived when not measured), and runs through;
* ``skip=T``: the same, with the first ``T`` seconds left out of the comparison (a
  transient the model is not asked to reproduce);
* ``periodic=P``: the record's last period ``P`` [s] (a whole number of samples) repeated
  until the simulated response repeats itself (the periodic steady state), and its last
  period compared with the record's last period.

The measured force is interpolated band-limited between the samples (polyphase FIR; a
zero-padded spectrum in the periodic case: ``structure.refine.segments.upsample``) onto the
RK4 step grid.  NRMSE = rms(sim - meas) / rms(meas) (``structure.refine.stats``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.io.record import BoomRecord, Record
from structure.boom import Boom
from structure.refine import stats
from structure.refine.segments import upsample

Array = NDArray[np.float64]
#: RK4 steps per sample are chosen for 0.15 rad per step (structure.simulate.integrate)
OMEGA_H = 0.15
#: steady state: the last two simulated periods agree to this fraction of the response RMS
PERIODIC_TOL = 1e-6
MAX_PERIODS = 200


@dataclass(frozen=True)
class Channel:
    """Error of one channel.

    Parameters
    ----------
    name : str   ``"x"``, ``"v"`` (single joint) or ``"x[i]"``, ``"v[i]"`` (boom)
    unit : str
    rmse : float  [unit]
    nrmse : float  [-]
    rms_measured : float  [unit]
    """

    name: str
    unit: str
    rmse: float
    nrmse: float
    rms_measured: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"name": self.name, "unit": self.unit, "rmse": self.rmse, "nrmse": self.nrmse,
                "rms_measured": self.rms_measured}


@dataclass(frozen=True, eq=False)
class Score:
    """A model against a record.

    Parameters
    ----------
    channels : tuple of Channel
    mode : str   "start", "skip" or "periodic"
    t_compared : (float, float)  [s]   the compared span of the record
    n_compared : int   samples compared
    periods : int   periods simulated (periodic mode)
    substeps : int   RK4 steps per sample
    success : bool   message : str
    t, x_sim, v_sim, x_meas, v_meas : arrays   the compared series ((n, N))
    """

    channels: tuple[Channel, ...]
    mode: str
    t_compared: tuple[float, float]
    n_compared: int
    periods: int
    substeps: int
    success: bool
    message: str
    t: Array
    x_sim: Array
    v_sim: Array
    x_meas: Array
    v_meas: Array

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no time series)."""
        return {"mode": self.mode, "t_compared": list(self.t_compared),
                "n_compared": self.n_compared, "periods": self.periods,
                "substeps": self.substeps, "success": self.success, "message": self.message,
                "channels": [c.to_dict() for c in self.channels]}

    def channel(self, name: str) -> Channel:
        """The channel called ``name``."""
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(name)


def _substeps(boom: Boom, x0: Array, v0: Array, dt: float) -> int:
    from structure.simulate.integrate import suggest_dt

    h = suggest_dt(boom, x0, v0)
    return max(1, math.ceil(dt / h - 1e-9))


def _run(boom: Boom, f: Array, dt: float, r: int, x0: Array, v0: Array
         ) -> tuple[Array, Array, bool, str]:
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sampled

    h = dt / r
    tf = np.arange(f.shape[0], dtype=float) * h
    load = Sampled(tf, f, tuple(range(1, boom.n_nodes + 1)), source="measured force")
    state = "earth" if boom.g_eff != 0.0 else "orbit"
    res = simulate(boom, load, float(tf[-1]), state=state, x0=x0, v0=v0, dt=h,
                   output_interval=dt, energy=False)
    # the force is given on the step grid itself: the note that the step is not finer
    # than the load's sample spacing says nothing here
    notes = [m for m in res.notes if not m.startswith("step ")]
    if not res.success:
        return res.x, res.v, False, res.message
    return res.x, res.v, True, "; ".join(notes) or "ok"


def score(boom: Boom, record: Record | BoomRecord, *, periodic: float | None = None,
          skip: float | None = None, substeps: int | None = None) -> Score:
    """Simulate ``boom`` with the record's force and measure the error per channel.

    Parameters
    ----------
    boom : Boom   the model (a joint: :func:`structure.discover.compare.rig_boom`)
    record : Record (one node) or BoomRecord   ``t``, ``force``, ``x``, optionally ``v``
    periodic : float, optional  [s]   the period: compare the periodic steady state
    skip : float, optional  [s]   leave the first ``skip`` seconds out of the comparison
    substeps : int, optional   RK4 steps per sample (default: from the boom's stiffness)

    Returns
    -------
    Score
    """
    from structure.discover.compare import as_boom_record

    if periodic is not None and skip is not None:
        raise InputError("give --periodic or --skip, not both")
    rec = as_boom_record(record)
    if rec.force is None or rec.x is None:
        raise InputError(f"{rec.source}: score needs the force and the displacement x")
    if rec.n_nodes != boom.n_nodes:
        raise InputError(f"{rec.source}: the record has {rec.n_nodes} node(s), the model "
                         f"{boom.source} has {boom.n_nodes}")
    t = rec.t
    dt = np.diff(t)
    if t.size < 4 or np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise InputError(f"{rec.source}: score needs a uniformly sampled record of >= 4 samples")
    h = float(dt.mean())
    v_measured = rec.v is not None
    if rec.v is None:
        from joints.measure.channels import complete

        rec = complete(rec.replace(a=None))
    x, v, F = rec.x, rec.v, rec.force
    assert x is not None and v is not None and F is not None
    r = substeps if substeps is not None else _substeps(boom, x[0], v[0], h)
    if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
        raise InputError(f"substeps must be an integer >= 1, got {substeps!r}")
    periods = 0
    if periodic is not None:
        if not (math.isfinite(periodic) and periodic > 0):
            raise InputError(f"--periodic must be a period > 0 s, got {periodic!r}")
        npd = periodic / h
        if abs(npd - round(npd)) > 1e-6 * npd or round(npd) < 4:
            raise InputError(f"--periodic {periodic:g} s must be a whole number (>= 4) of "
                             f"sample intervals ({h:g} s); it is {npd:.6g}")
        npd = int(round(npd))
        if npd > t.size:
            raise InputError(f"--periodic {periodic:g} s is longer than the record "
                             f"({t[-1] - t[0]:g} s)")
        sl = slice(t.size - npd, t.size)
        per = np.column_stack([_periodic_fine(F[sl, j], r) for j in range(F.shape[1])])
        xs0, vs0 = x[sl][0], v[sl][0]
        prev = None
        ok, msg = True, "ok"
        scale = float(np.sqrt(np.mean(x[sl] ** 2))) or 1.0
        for k in range(1, MAX_PERIODS + 1):
            periods = k
            xs, vs, ok, msg = _run(boom, per, h, r, xs0, vs0)
            if not ok:
                break
            xs0, vs0 = xs[-1], vs[-1]
            xs, vs = xs[:-1], vs[:-1]
            if prev is not None and np.sqrt(np.mean((xs - prev) ** 2)) <= PERIODIC_TOL * scale:
                break
            prev = xs
        else:
            msg = f"not periodic to {PERIODIC_TOL:g} after {MAX_PERIODS} periods"
            ok = False
        xm, vm, tc = x[sl], v[sl], t[sl]
        mode = "periodic"
    else:
        x_sim, v_sim, ok, msg = _run(boom, np.column_stack(
            [upsample(F[:, j], r, "bandlimited") for j in range(F.shape[1])]), h, r, x[0], v[0])
        n0 = 0
        mode = "start"
        if skip is not None:
            if not (math.isfinite(skip) and skip >= 0):
                raise InputError(f"--skip must be a time >= 0 s, got {skip!r}")
            n0 = int(np.searchsorted(t - t[0], skip - 1e-9 * h))
            if n0 >= t.size - 1:
                raise InputError(f"--skip {skip:g} s leaves nothing of the record "
                                 f"({t[-1] - t[0]:g} s) to compare")
            mode = "skip"
        n = x_sim.shape[0]
        xs, vs = x_sim[n0:n], v_sim[n0:n]
        xm, vm, tc = x[n0:n], v[n0:n], t[n0:n]
    chans = []
    one = rec.n_nodes == 1 and isinstance(record, Record)
    for i in range(rec.n_nodes):
        sx = "x" if one else f"x[{i + 1}]"
        chans.append(_channel(sx, "m", xs[:, i], xm[:, i]))
    if v_measured:
        for i in range(rec.n_nodes):
            sv = "v" if one else f"v[{i + 1}]"
            chans.append(_channel(sv, "m/s", vs[:, i], vm[:, i]))
    return Score(tuple(chans), mode, (float(tc[0]), float(tc[-1])), int(tc.size), periods, int(r),
                 bool(ok), msg, tc, xs, vs, xm, vm)


def _periodic_fine(fp: Array, r: int) -> Array:
    """One period ``fp`` (n values) on a grid ``r`` times finer, its wrap-around sample added:
    ``n r + 1`` values (zero-padded spectrum)."""
    n = fp.size
    if r == 1:
        return np.append(fp, fp[0])
    S = np.fft.rfft(fp)
    if n % 2 == 0:
        S[-1] = 0.0   # the Nyquist bin of an even period has no defined phase
    P = np.zeros(n * r // 2 + 1, complex)
    P[:S.size] = S
    full = np.fft.irfft(P * r, n=n * r)
    return np.append(full, full[0])


def _channel(name: str, unit: str, sim: Array, meas: Array) -> Channel:
    rm = float(np.sqrt(np.mean(meas ** 2)))
    e = stats.rmse(sim, meas)
    return Channel(name, unit, e, e / rm if rm > 0 else float("inf"), rm)
