"""The hand-written C of an FMU around the shared core: the instance layer and the FMI wrappers.

``fs_instance.c/.h`` (FMI-agnostic: state, parameters, sub-stepping, Model Exchange modes,
FMU state, messages), ``fmi2_wrapper.c`` and ``fmi3_wrapper.c`` (the standard's functions),
``fs_core.c`` (compiles ``structure/native/boom_core.c`` with hidden visibility).
:mod:`export.package` copies them into an FMU's ``sources/``; this package holds only files.
"""
