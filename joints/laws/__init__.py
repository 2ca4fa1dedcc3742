"""Joint laws: the registry of law types, surfaces of named terms, lookup tables.

Importing this package registers every law type (:data:`joints.laws.base.TERM_TYPES`).
"""

from joints.laws import memory as memory  # noqa: F401  (the laws with internal states)
from joints.laws import terms as terms  # noqa: F401  (defines and registers the law classes)
