"""replay: flight-log replay of an integrated INS/GNSS.

Packages, in layers (each imports only those below it; :mod:`foundation` has the diagram):
``replay`` (the command line), ``recordings`` (Rerun ``.rrd``), ``ingest`` (telemetry to 100 Hz
truth, IMU and GNSS in MCAP), ``fusion`` (strapdown INS, error model, closed-loop Kalman
filter), ``foundation`` (errors, atomic outputs, units, progress). Conventions are stated once,
in :mod:`fusion`.
"""

from foundation import __version__

__all__ = ["__version__"]
