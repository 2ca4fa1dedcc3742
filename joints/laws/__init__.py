"""Joint laws: the registry of term types, surfaces of named terms, lookup tables."""
