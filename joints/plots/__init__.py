"""Figures of one joint: force-state maps in the paper's style and linearizations."""
