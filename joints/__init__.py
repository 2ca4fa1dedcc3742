"""forcestate.joints: one joint, from a measured record to a stored joint law.

Records and their validation, the instrument chain, force-state maps, joint laws
(fitted surfaces of named terms and lookup tables), fitting, and linearization.
This package never imports ``structure`` or ``export``.
"""
