"""``python -m motorblocks``: the same as the ``motorblocks`` command."""
from motorblocks.cli import main

raise SystemExit(main())
