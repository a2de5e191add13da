"""The command line, ``accelcal`` (Qt-free): one module per command over ``calib_engine`` and
``devices``; ``app.cli.commands`` builds the parser and is the console script's entry point.

May import: ``calib_engine``, ``devices``, ``app.model``; the GUI only lazily, from the ``gui``
command and the PDF certificate (import-linter's contract lists those two exceptions).
"""

# ``app.cli:main`` / ``app.cli:gui_main`` were the console scripts' entry points before the
# commands moved into app.cli.commands: every existing install still calls them by that path.
from app.cli.commands import gui_main, main  # noqa: E402,F401
