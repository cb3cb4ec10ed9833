"""``python -m axebot``: the ``axebot`` command without the script on the PATH."""

import sys

from axebot.cli import main

sys.exit(main())
