"""Tolerances of the physics tests, in one place, each with the reason it is what it is.

Sections are added per topic; a test imports its constants from here.
"""

# --- identification on the virtual rig (issue: foundation) -------------------------------
# Targets of the foundation issue for rig records set up like the paper's (noise 0.5 % of
# each channel's RMS, delays up to 0.5 ms corrected from a calibration record, drift
# present), drive at or below resonance.  The paper reached 1.5-4 %.
IDENT_K_REL = 0.005      # linear stiffness k
IDENT_C_REL = 0.03       # viscous damping c
IDENT_FC_REL = 0.03      # Coulomb level fc
IDENT_K3_REL = 0.03      # cubic stiffness k3
IDENT_GAP_REL = 0.05     # deadband gap
IDENT_KCONTACT_REL = 0.05  # deadband contact stiffness
