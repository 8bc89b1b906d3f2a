"""foundation: what every layer of replay stands on, and nothing above it.

``errors`` (the one-paragraph :class:`~foundation.errors.InputError`), ``atomic`` (outputs
whole or not at all, checked before the work), ``units`` (the one quantity parser, with
dimensions), ``input_files`` (reading the files users give: bytes, TOML), ``progress``
(the per-stage progress bars and tables the stages report through).

Layers, each importing only those below it (checked by import-linter in CI)::

    replay        the command line: parses, calls, prints
    recordings    Rerun .rrd writing and reading, reports, exports
    ingest        telemetry and logs -> consistent motion -> IMU, GNSS, baro -> MCAP
    fusion        earth, rotation, states, profiles, strapdown, error model, filter, smoother,
                  observability, summary
    foundation    errors, atomic outputs, units, input files, progress
"""

__version__ = "0.1.0"
