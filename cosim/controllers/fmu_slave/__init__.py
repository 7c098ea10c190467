"""The FMU slave of ``python -m cosim export-fmu`` (:mod:`cosim.runs.fmu_export`).

``ism_uio_slave.py`` is shipped inside the exported FMU as its Python source (pythonfmu's
``resources/``), so it imports numpy and pythonfmu only, never cosim: an FMU is used outside this
project. It lives in this package so that a plain checkout, an editable install and a wheel all
find it beside the code that builds the FMU.
"""
