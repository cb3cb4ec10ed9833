"""UART supervision (the lowest priority): a telemetry line to the computer (§5).

Every ``period`` one line, NMEA style, checksum = XOR of the bytes between '$'
and '*':

    $AXB,<t_ms>,<mode>,<x_mm>,<y_mm>,<theta_mrad>,<r1>..<r8>,<bearing_ddeg>,<ax_mg>,<ay_mg>*<XX>\\r\\n

``r1..r8`` are the GP2D02 bytes (255 invalid); bearing in tenths of a degree
(-1 before the first reading). Documented in docs/design.md.
"""

from __future__ import annotations

from nodes.psoc.tasks.shared import periodic_jobs
from nodes.rtos import compute


def telemetry_line(t_ms: int, mode: str, pose, ranges, bearing_deg, accel_g) -> bytes:
    x, y, theta = pose
    bearing = -1 if bearing_deg is None else round(bearing_deg * 10)
    fields = ["AXB", str(t_ms), mode, str(round(x * 1000)), str(round(y * 1000)), str(round(theta * 1000)),
              *map(str, ranges), str(bearing), str(round(accel_g[0] * 1000)), str(round(accel_g[1] * 1000))]
    body = ",".join(fields)
    checksum = 0
    for byte in body.encode():
        checksum ^= byte
    return f"${body}*{checksum:02X}\r\n".encode()


class UartTask:
    def __init__(self, fw) -> None:
        self.fw = fw

    def run(self):
        fw, spec = self.fw, self.fw.cfg.uart

        def body():
            st = fw.state
            line = telemetry_line(fw.now() // 1_000_000, st.mode, fw.odometry.pose, st.ranges_raw,
                                  st.bearing_deg, st.accel_g)
            yield compute(spec.cost_ns)
            busy_ns = fw.uart.put_string(line)
            if busy_ns:
                yield compute(busy_ns)                     # UART_PutString waits for buffer space
            st.uart_lines += 1
        return periodic_jobs(fw, "uart", spec.period_ticks, body)
