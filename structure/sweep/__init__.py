"""Declarative sweeps run through Dask: :mod:`~structure.sweep.spec` (the sweep file),
:mod:`~structure.sweep.fields` (boom fields by name), :mod:`~structure.sweep.analyses` (what a
point runs), :mod:`~structure.sweep.grid` (points and draws), :mod:`~structure.sweep.run`
(Dask), :mod:`~structure.sweep.results` (the tidy table, failures, figures),
:mod:`~structure.sweep.frf` (the harmonic-balance adapter)."""
