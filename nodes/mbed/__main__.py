"""``python -m nodes.mbed``: the run's node ``mbed`` (``python -m network.node_process --role mbed``)."""

import sys

from network.node_process import main

sys.exit(main("mbed"))
