"""The diffbot's boards: the motor board (motor_board.py), the host (host.py), their DBC."""
