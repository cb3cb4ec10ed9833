"""The AxeBot's message contract, shared by its nodes: the CAN frames (``axebot.dbc``, read
through ``can_frames``) and the NetPC ⇄ mbed Ethernet messages (``ethernet``)."""
