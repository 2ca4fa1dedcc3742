"""Linearization of a joint law about its 1 g (Earth) and unloaded (space) states."""
