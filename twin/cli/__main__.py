"""``python -m twin.cli``: the ``ddh-twin`` command."""

from twin.cli import main

raise SystemExit(main())
