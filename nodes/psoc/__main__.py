import sys

from network.node_process import main
from nodes.psoc.node import PsocNode

sys.exit(main("psoc", "PSoC 5LP: firmware on the emulated FreeRTOS kernel", PsocNode))
