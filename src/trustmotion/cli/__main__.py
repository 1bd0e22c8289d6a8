"""``python -m trustmotion.cli`` is the ``trustmotion`` command."""

import sys

from trustmotion.cli import main

sys.exit(main())
