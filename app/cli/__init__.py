"""The command line, ``accelcal`` (Qt-free): one module per command over ``calib_engine`` and
``devices``; ``app.cli.commands`` builds the parser and is the console script's entry point.

May import: ``calib_engine``, ``devices``, ``app.model``; the GUI only lazily, from the ``gui``
command and the PDF certificate (import-linter's contract lists those two exceptions).
"""
