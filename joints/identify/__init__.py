"""Identification: force-state maps, fitted surfaces of named terms, term choice, residuals."""
