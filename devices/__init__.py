"""AccelCal device layer: transports, frame parsers, simulator, recording (no Qt).

Where things are:

- ``devices.urls``: device URLs (``serial://``, bare paths, pyserial URLs, ``hid://VID:PID[/serial]``,
  ``sim://``, ``replay://``) -> transport + parser.
- ``devices.transports``: ``SerialTransport`` (pyserial), ``HidTransport`` (hidapi),
  ``SimTransport`` / ``SimulatedBoard`` (the engine's BoardSimulator on the wire), ``ReplayTransport``.
- ``devices.parsers``: ``make_parser(fmt)`` for auto, csv, plotter, motioncal, binary, hid;
  the binary frame format is documented in ``devices.parsers.binary``, HID layouts in
  ``devices.parsers.hid_layout``.
- ``devices.stream``: ``SampleStream`` (reader thread + ring buffer + subscriptions + stats +
  events): the API the GUI and CLI consume; its module docstring is the reference.
- ``devices.recorder.record``: a stream into a session file; ``devices.live``: ``live_batches``,
  ``record_until_calibratable`` and its stop rule ``enough_poses`` (for ``accelcal calibrate URL``).
- ``devices.virtual_port``: the simulated board on a pty (``accelcal sim --pty``), ``SentLog``.
- ``devices.discovery``: ``list_devices()`` for ``accelcal devices``.
- ``tests.fakes.hid``: ``FakeHid``; ``devices.faults``: ``FaultInjector``.
- ``devices.firmware``: an Arduino MPU-6050 sketch and the portable C frame encoder.
- ``app.bench.devices``: ``accelcal bench devices``.
"""
