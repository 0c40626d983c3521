"""``python -m twin ...`` is the ``twin`` command."""

from twin.cli.main import main

raise SystemExit(main())
