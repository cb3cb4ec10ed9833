"""``python -m nodes.netpc``: the run's node ``netpc`` (``python -m network.node_process --role netpc``)."""

import sys

from network.node_process import main

sys.exit(main("netpc"))
