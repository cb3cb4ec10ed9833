import sys

from network.node_process import main
from nodes.mbed.gateway import MbedGateway

sys.exit(main("mbed", "mbed LPC1768: Ethernet <-> CAN gateway", MbedGateway))
