"""The paper's experiments as virtual-rig set-ups: what is attached, how it is driven, what
is fitted.

The reference test article is a 2 kg mass on steel flexures at 11 Hz (``joints.rig.Rig()``);
the linear velocity transducer adds its own small friction (paper, Fig. 8: "less than 1 N")
to every test.  Values chosen to resemble the paper's:

* light air damper: orifice damping 6 N s/m (the bench calibration's 5.95), air column
  3000 N/m in series (a Maxwell element), so its stiffness rises with frequency (Table 2);
* friction device: 6 N with a microslip ramp over the first 50 mm/s (the paper's words);
* cubic wire: 4.5e9 N/m^3 (the paper's fitted 45 x 10^8);
* rubber-covered bumpers: 0.5 mm clearance each side, 1.5e4 N/m contact stiffness and
  15 N s/m contact damping (a "soft" impact), together with 5 N of friction as in the paper.

Drives are the paper's ramped sines at constant force amplitude (so the amplitude falls with
frequency above resonance, as in Figs. 6-8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from joints.rig import AirDashpot, Bumpers, CubicSpring, Friction, LVTFriction, Rig

MASS = 2.0  # [kg] the test mass, known (weighed) as in the paper
LVT = LVTFriction(fc=0.6, v_slip=0.005)
DAMPER = AirDashpot(k_air=3000.0, c=6.0)
FRICTION = Friction(fc=6.0, v_slip=0.05)
CUBIC = CubicSpring(k3=4.5e9)
BUMPERS = Bumpers(gap=0.5e-3, k=1.5e4, c=15.0)
BUMPER_FRICTION = Friction(fc=5.0, v_slip=0.05)


@dataclass(frozen=True)
class Drive:
    """One ramped-sine drive.

    Parameters
    ----------
    frequency : float  [Hz]
    amplitude : float  [N]   peak shaker force
    """

    frequency: float
    amplitude: float


@dataclass(frozen=True)
class Experiment:
    """One of the paper's test configurations.

    Parameters
    ----------
    key : str           short name used in file names and the summary
    title : str
    paper : str         the paper's figures and table it reproduces
    rig : Rig
    terms : tuple of str   the surface fitted (the rig's memoryless elements; the air
                        dashpot is fitted as the plane it looks like at one frequency)
    drives : tuple of Drive
    flexure_removed : bool   plot the map with the flexure stiffness taken out (paper:
                        "The linear effect of the flexure stiffness has been removed from this
                        and subsequent plots", Figs. 10-12)
    """

    key: str
    title: str
    paper: str
    rig: Rig
    terms: tuple[str, ...]
    drives: tuple[Drive, ...]
    flexure_removed: bool = False


def experiments(quick: bool) -> tuple[Experiment, ...]:
    """The five configurations; ``quick`` keeps one drive below resonance for each."""
    bare = Rig(mass=MASS)
    full = {
        "spring": (Drive(5.0, 20.0), Drive(20.0, 20.0), Drive(50.0, 20.0)),
        "damper": (Drive(5.0, 20.0), Drive(20.0, 20.0), Drive(50.0, 20.0)),
        # at 50 Hz the paper's constant force would keep the mass inside the microslip band
        # (v < 50 mm/s: the device is then a viscous damper); 120 N moves it out of it
        "friction": (Drive(5.0, 30.0), Drive(20.0, 30.0), Drive(50.0, 120.0)),
        "cubic": (Drive(5.0, 25.0), Drive(20.0, 25.0)),
        "bumpers": (Drive(5.0, 40.0), Drive(20.0, 20.0)),
    }
    drives = {k: (v[0],) for k, v in full.items()} if quick else full
    return (
        Experiment("spring", "Spring-mass system", "Figs. 6-8, Table 1", bare.attach(LVT),
                   ("linear", "coulomb"), drives["spring"]),
        Experiment("damper", "Viscous damping: light air dashpot", "Fig. 9, Table 2",
                   bare.attach(DAMPER, LVT), ("linear", "coulomb"), drives["damper"]),
        Experiment("friction", "Coulomb friction", "Fig. 10, Table 3",
                   bare.attach(FRICTION, LVT), ("linear", "coulomb", "coulomb"),
                   drives["friction"], flexure_removed=True),
        Experiment("cubic", "Cubic spring", "Fig. 11", bare.attach(CUBIC, LVT),
                   ("linear", "cubic", "coulomb"), drives["cubic"], flexure_removed=True),
        Experiment("bumpers", "Friction plus impact bumpers", "Figs. 12a, 12b",
                   bare.attach(BUMPER_FRICTION, BUMPERS, LVT),
                   ("linear", "coulomb", "coulomb", "deadband"), drives["bumpers"],
                   flexure_removed=True),
    )


def ramp_period(frequency: float, seconds: float) -> float:
    """A ramp of about ``seconds`` [s] holding a whole number of drive cycles plus a golden
    fraction, so that successive spirals interleave and fill the (x, v) plane instead of
    retracing the same turns [s]."""
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    return (max(2, round(seconds * frequency)) + golden) / frequency
