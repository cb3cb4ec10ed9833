import sys

from network.node_process import main
from plant.participant import PlantNode

sys.exit(main("plant", "AxeBot plant: rigid body, motors, encoders and sensors", PlantNode))
