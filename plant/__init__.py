"""The physical AxeBot and its world: rigid body, drives, encoders, sensors, arena.

The facade is :class:`plant.model.Plant`; the equations and the choice of the step
are in docs/plant.md; every parameter is in axebot/scenarios/base/plant.toml.
"""
