"""``python -m nodes.psoc``: the run's node ``psoc`` (``python -m network.node_process --role psoc``)."""

import sys

from network.node_process import main

sys.exit(main("psoc"))
