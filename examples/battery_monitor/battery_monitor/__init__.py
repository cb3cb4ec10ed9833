"""An example node for the AxeBot emulator: a battery-monitor board (firmware on the
emulator's RTOS kernel) on the AxeBot's CAN bus, with frames of its own (battery.dbc)."""
