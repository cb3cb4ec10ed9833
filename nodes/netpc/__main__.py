import sys

from network.node_process import main
from nodes.netpc.agent import NetpcAgent

sys.exit(main("netpc", "DIL/NetPC 2486: the high-level agent", NetpcAgent))
