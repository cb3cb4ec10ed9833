"""Frames per second through the CAN medium, and real-time factor of a saturated bus.

    .venv/bin/python benchmarks/bench_can.py [--seconds 10] [--json]

1. medium: a 100 %-loaded 1 Mbit/s bus (three nodes, each offering more 8-byte frames
   than the bus carries) advanced in 1 ms windows, as the hub does: submit + advance;
2. the same with every delivered frame broadcast by the socketcand endpoint to a
   python-can ``socketcand`` client in another process (as ``can.logger`` would be);
3. the same with bit errors (BER 1e-4) so error frames and retransmissions happen.
Reported: frames per wall second and virtual seconds per wall second (> 1 = faster
than real time).
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time

import can

from network.can.medium import CanMedium, FrameDelivered
from network.can.socketcand import SocketcandServer

WINDOW_NS = 1_000_000
CLIENT = r"""
import can, logging, sys, time
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=int(sys.argv[1]))
print("ready", flush=True)
n, last = 0, time.monotonic()
while time.monotonic() - last < 2.0:
    if bus.recv(0.5) is not None:
        n, last = n + 1, time.monotonic()
bus.shutdown()
print(n, flush=True)
"""


def saturated_run(virtual_s: float, faults=None, server: SocketcandServer | None = None) -> dict:
    med = CanMedium(bitrate=1_000_000, seed=1, faults=faults)
    for name in ("mbed", "psoc", "tools"):
        med.attach(name)
    payload = bytes(range(8))
    frames = 0
    t = 0
    end = int(virtual_s * 1e9)
    start = time.perf_counter()
    while t < end:
        for k, name in enumerate(("mbed", "psoc", "tools")):      # 3 x 3 frames per ms offered, ~8.2 carried
            for j in range(3):
                med.submit(name, t + j * 333_333, can.Message(arbitration_id=0x100 + 16 * k + j, data=payload,
                                                              is_extended_id=False))
        events = med.advance(t + WINDOW_NS)
        delivered = [e.msg for e in events if isinstance(e, FrameDelivered)]
        frames += len(delivered)
        if server is not None:
            server.broadcast_many(delivered)
        t += WINDOW_NS
    wall = time.perf_counter() - start
    stats = med.stats()
    return {"virtual_s": virtual_s, "wall_s": round(wall, 3), "frames": frames,
            "frames_per_wall_s": round(frames / wall), "frames_per_virtual_s": round(frames / virtual_s),
            "realtime_factor": round(virtual_s / wall, 2), "bus_load": round(stats["bus_load"]["since_start"], 4),
            "error_frames": stats["errors"]}


def with_socketcand(virtual_s: float) -> dict:
    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    with SocketcandServer() as server:
        client = subprocess.Popen([sys.executable, "-c", CLIENT, str(server.port)], stdout=subprocess.PIPE, text=True)
        try:
            assert client.stdout.readline().strip() == "ready"
            time.sleep(0.1)
            result = saturated_run(virtual_s, server=server)
            received = int(client.stdout.readline())
            client.wait(timeout=30)
        finally:
            if client.poll() is None:
                client.kill()
                client.wait()
    result["client_received"] = received
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="virtual seconds per case")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = {"medium": saturated_run(args.seconds),
               "medium+socketcand": with_socketcand(args.seconds),
               "medium, BER 1e-4": saturated_run(args.seconds, faults={"bit_error_rate": 1e-4})}
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"{'case':<20} {'frames':>8} {'fr/virt s':>10} {'fr/wall s':>10} {'x real time':>11} {'load':>6} {'errors':>7}")
    for name, r in results.items():
        print(f"{name:<20} {r['frames']:>8} {r['frames_per_virtual_s']:>10} {r['frames_per_wall_s']:>10} "
              f"{r['realtime_factor']:>11} {r['bus_load']:>6} {r['error_frames']:>7}"
              + (f"  (client got {r['client_received']})" if "client_received" in r else ""))


if __name__ == "__main__":
    main()
