"""ingest: 1 Hz flight telemetry to mutually consistent 100 Hz truth, IMU increments and GNSS.

Modules: ``telemetry`` (CSV reader), ``column_map`` (column maps), ``frames`` (the only place
where NED and forward-right-down appear), ``trajectory`` (smoothing splines and the kinematics
of the consistent motion), ``imu`` (instrument-error profiles and eqs. (10)-(15)), ``gnss`` (fixes,
velocity, baro), ``mcap_schema``, ``mcap_write``, ``mcap_read`` (the MCAP file: layout, writer,
reader), ``pipeline`` (the whole stage), ``flightplan`` (the generator of the bundled
``il96.csv``). Conventions: see :mod:`fusion`.
"""
