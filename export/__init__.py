"""forcestate.export: the boom as an FMU (FMI 2.0 / 3.0), and a co-simulation master.
Depends on ``structure`` (and so ``joints``) and fmpy.

* :mod:`export.package` -- ``export_fmu(boom, path, fmi=2, kind="cs", step=..)``: the FMU
* :mod:`export.variables` -- the FMU's variables (names, value references, units)
* :mod:`export.datagen` -- the generated data header ``boom_data.h`` (the boom as C arrays)
* :mod:`export.model_description` -- ``modelDescription.xml``, ``buildDescription.xml``
* :mod:`export.build` -- compiling with the system C compiler, cached; exported symbols
* :mod:`export.validate` -- fmpy's validation, the symbol check, a rebuild from sources
* :mod:`export.cosim` -- a fixed-step co-simulation master (FMUs through fmpy, Python models)
* :mod:`export.cosim_plots` -- figures of co-simulation results
* ``export/fmi/`` -- the hand-written C around the shared core (instance layer, wrappers)
"""
