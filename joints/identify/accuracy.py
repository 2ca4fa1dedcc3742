"""The accuracy identification promises on records like the paper's, one number per parameter.

For a rig record set up like the paper's (noise 0.5 % of each channel's RMS, channel delays
up to 0.5 ms corrected by a proof-mass calibration, accelerometer drift present), driven at
or below the joint's resonance, ``identify`` recovers each parameter within these relative
errors of the truth (the paper's own planar fits reached 1.5-4 %).  The paper study reports
against them and the tests assert them, from this one table.
"""

from __future__ import annotations

#: largest relative error by parameter, keyed ``type.param`` (``coulomb#1``: the first
#: Coulomb term of a surface)
TARGETS: dict[str, float] = {
    "linear.k": 0.005,       # linear stiffness
    "linear.c": 0.03,        # viscous damping
    "coulomb#1.fc": 0.03,    # Coulomb level
    "cubic.k3": 0.03,        # cubic stiffness
    "deadband.gap": 0.05,    # deadband half clearance
    "deadband.k": 0.05,      # contact stiffness
}
