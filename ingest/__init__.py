"""ingest: 1 Hz flight telemetry to mutually consistent 100 Hz truth, IMU increments and GNSS.

Modules, by what they do:

* reading: ``telemetry`` (the CSV reader) with ``telemetry_csv`` (the table: cells, rows, time
  order, one aircraft of many) and ``telemetry_checks`` (physical plausibility, units),
  ``column_map`` (column maps), ``rawlog``, ``ulog``, ``ulog_imu``, ``imu_csv``, ``log_streams``
  (real IMU + GNSS logs), ``frames`` (the only place where NED, ENU and forward-right-down
  appear), ``segments`` (records with gaps);
* reconstruction: ``consistency``, ``noise``, ``smoothing``, ``attitude``, ``envelope``,
  ``reconstruction`` (a real track made into motion an aircraft can fly), ``trajectory``
  (smoothing splines and the kinematics of the consistent motion), ``kinematics``;
* synthesis: ``imu`` (eqs. (10)-(15) applied), ``gnss`` (fixes, velocity, baro), ``pipeline``
  (the whole stage), ``cache`` (the MCAP reused while nothing it depends on changed);
* the MCAP file: ``mcap_schema``, ``mcap_write``, ``mcap_read`` (layout, writer, reader);
* generated motion: ``flightplan`` (the generator of the bundled ``il96.csv``), ``motions`` (the
  nine test motions of the method), ``motion_study`` (the observability and sensitivity studies
  run on them).

Conventions: see :mod:`fusion`.
"""
