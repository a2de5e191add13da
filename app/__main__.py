"""``python -m app``: the same as the ``accelcal`` command."""

from app.cli.commands import main

raise SystemExit(main())
