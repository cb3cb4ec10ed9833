"""``python -m plant``: the run's node ``plant`` (``python -m network.node_process --role plant``)."""

import sys

from network.node_process import main

sys.exit(main("plant"))
