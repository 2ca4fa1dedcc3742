"""Earth versus space: the identified joints linearized about their 1 g and orbit states
(the paper's Eq. 4 and Fig. 13), and which identified joint file can carry the 1 g load.

The paper's closing section: a joint tested on the ground carries the weight of what it holds
and sits at another state than the same joint in orbit, so its local slopes (stiffness and
damping) differ.  Here the joints the study identified are read back from their joint files
(exactly what ``forcestate linearize`` reads) and linearized with
:func:`joints.linearize.reference.earth_vs_space`.

The setting: the rig stood with its flexure axis vertical, so every joint carries the weight
of the 2 kg test mass, ``P = M g`` (no off-loading suspension).  Each joint is taken from its
lowest-frequency test (5 Hz, below resonance), the test that moved the mass furthest and so
covers the widest range of states; the tests above resonance moved it too little to carry
that load inside their tested range (the joint-file table of the report says which).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from joints.errors import InputError
from joints.io.jointfile import load_joint
from joints.linearize.linearization import valid_range
from joints.linearize.reference import earth_state, earth_vs_space
from joints.plots.linearization import plot_earth_space
from joints.plots.maps import save_png

G = 9.80665  # [m/s^2] standard gravity (the preload is a 1 g weight)
#: secant amplitude [m]: keeps the Earth orbit of the cubic joint (x0 = 1.21 mm, tested to
#: about 1.85 mm) inside its tested range, and is a motion the 5 Hz tests covered many times
AMPLITUDE = 0.5e-3
#: the joints of the Fig. 13 analogue: experiment key -> short name in the report
FIG13 = {"cubic": "cubic spring", "friction": "Coulomb friction",
         "bumpers": "friction plus bumpers"}


def command(joint_file: str, preload: float, offload: float, amplitude: float,
            frequency: float) -> str:
    """The ``forcestate linearize`` command that reproduces an entry (run in the output folder)."""
    # repr: the printed values are the floats the study used, to the last digit
    off = f" --offload {offload!r}" if offload else ""
    hz = f"{frequency:g}" if float(f"{frequency:g}") == frequency else repr(frequency)
    return (f"forcestate linearize {joint_file} --preload {preload!r}{off} "
            f"--amplitude {amplitude!r} --frequency {hz}")


def carrying(path: Path, preload: float, offload: float) -> dict[str, Any]:
    """Tested range of a joint file's surface and whether it carries the preload within it.

    Returns ``{"x_range" [m], "v_range" [m/s], "load_range" [N]: (min, max) of f(x, 0) over
    the tested x range, "carries": bool, "why": the reason when it does not}``.
    """
    law = load_joint(path).law("surface")
    rng = valid_range(law)
    out: dict[str, Any] = {"x_range": None, "v_range": None, "load_range": None,
                           "carries": True, "why": ""}
    if rng is not None:
        xs = np.linspace(rng[0][0], rng[0][1], 401)
        f = np.asarray(law.force(xs, 0.0), float)
        out.update(x_range=list(rng[0]), v_range=list(rng[1]),
                   load_range=[float(f.min()), float(f.max())])
    try:
        earth_state(law, preload, offload)
    except InputError as exc:
        out.update(carries=False, why=str(exc))
    return out


def _tidy(fig: Any, amplitude: float) -> None:
    """Fewer ticks on the 3-D panel (its narrow axes run the default labels together), and the
    report table's amplitude marked on the secant curves."""
    ax3, _, ax_k, ax_c = fig.axes[:4]
    ax3.xaxis.set_major_locator(MaxNLocator(5))
    ax3.yaxis.set_major_locator(MaxNLocator(5))
    for ax in (ax_k, ax_c):
        ax.axvline(amplitude * 1e3, color="0.35", linestyle=":", linewidth=1.0,
                   label=f"A = {amplitude * 1e3:g} mm of the report's table")
    ax_k.legend(fontsize=7)  # again, with the amplitude line


def earth_vs_space_study(files: dict[str, dict[str, Any]], out: Path, mass: float,
                         offload: float = 0.0, amplitude: float = AMPLITUDE,
                         say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Linearize each Fig. 13 joint about its 1 g and orbit states; write ``fig13_<key>.png``.

    Parameters
    ----------
    files : dict   experiment key -> {"file": joint file relative to ``out``, "drive_hz": Hz,
        "title": str}
    out : Path   the study's output folder
    mass : float  [kg]   carried mass; the preload is its weight ``P = mass * G`` [N]
    offload : float   fraction 0..1 of the weight carried by an off-loading suspension
    amplitude : float  [m]   secant amplitude (at each joint's test frequency)

    Returns
    -------
    dict   ``{"setting": {...}, "joints": {key: EarthSpace.to_dict() plus "file", "drive_hz",
    "figure", "command"}}``
    """
    say = say or (lambda _m: None)
    preload = mass * G
    joints: dict[str, Any] = {}
    for key in (k for k in FIG13 if k in files):
        info = files[key]
        say(f"Earth versus space: {FIG13[key]} joint")
        law = load_joint(out / info["file"]).law("surface")
        freq = float(info["drive_hz"])
        es = earth_vs_space(law, preload, offload, amplitude, freq)
        off = f", {100 * offload:g} % off-loaded" if offload else ""
        fig = plot_earth_space(
            law, preload=preload, offload=offload, frequency=freq, result=es,
            title=f"{info['title']}, identified at {freq:g} Hz: Earth (weight of the {mass:g} kg "
                  f"test mass, {preload:.4g} N{off}) versus space")
        _tidy(fig, amplitude)
        name = f"fig13_{key}.png"
        save_png(fig, out / name)
        joints[key] = {"file": info["file"], "drive_hz": freq, "figure": name,
                       "command": command(info["file"], preload, offload, amplitude, freq),
                       **es.to_dict()}
    return {"setting": {"mass": mass, "g": G, "preload": preload, "offload": offload,
                        "load": preload * (1.0 - offload), "amplitude": amplitude},
            "joints": joints}


def hysteretic_joint() -> Any:
    """The Fig. 13 analogue's joint with memory: the rig's flexure and cubic wire spring with a
    Jenkins slider (a bolted lap that sticks below 6 N through a spring as stiff as the
    flexure, and slips above it).  Not one of the paper's joints: the paper's map has no
    memory; this shows what a joint with memory does to the 1 g versus orbit comparison."""
    from joints.laws.memory import Jenkins
    from joints.laws.surface import Surface
    from joints.laws.terms import Cubic, Linear

    return Surface((Linear(k=9553.777060254497), Cubic(k3=4.5e9), Jenkins(k=9553.777060254497,
                                                                       fs=6.0)))


def hysteresis_study(out: Path, mass: float, frequency: float = 5.0, quick: bool = False,
                     say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Loops and describing functions of :func:`hysteretic_joint` in orbit and in 1 g;
    writes ``fig13_hysteresis.png``.

    Parameters
    ----------
    out : Path   the study's output folder
    mass : float  [kg]   carried mass; the preload is its weight ``mass * G`` [N]
    frequency : float  [Hz]   drive frequency of the cycles
    quick : bool   fewer amplitudes and coarser cycles

    Returns
    -------
    dict   :meth:`joints.linearize.hysteresis.EarthSpaceLoops.to_dict` plus ``"joint"`` (the
    law's terms) and ``"figure"``
    """
    from joints.linearize.hysteresis import earth_space_loops
    from joints.plots.hysteresis import hysteresis_figure

    (say or (lambda _m: None))("Earth versus space: a joint with memory (Jenkins slider)")
    law = hysteretic_joint()
    amps = np.geomspace(1e-4, 3e-3, 4 if quick else 9)
    h = earth_space_loops(law, mass * G, amps, frequency, steps=100 if quick else 300)
    save_png(hysteresis_figure(h, title=f"Jenkins slider (6 N) with the cubic flexure, "
                                        f"{mass * G:.3g} N in 1 g: loops and describing function "
                                        f"(cf. paper Fig. 13)"),
             out / "fig13_hysteresis.png")
    return {**h.to_dict(), "joint": [t.to_dict() for t in law.terms],
            "figure": "fig13_hysteresis.png"}
