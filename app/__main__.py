"""``python -m app``: the same as the ``accelcal`` command."""

from app.cli import main

raise SystemExit(main())
