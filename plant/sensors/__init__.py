"""The physics of the robot's sensors: what each one would output, not how it is read."""
