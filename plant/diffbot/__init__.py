"""The diffbot's world: a differential-drive plant (model.py) and its participant."""
