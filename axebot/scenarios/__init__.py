"""The built-in scenarios (TOML), registered under the ``axebot.scenarios`` entry point group."""
