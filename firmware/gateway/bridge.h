/* What the gateway does with a frame or a message: the AxeBot's CAN frames (axebot.dbc,
   through the code cantools generates from it) to and from the link's msgpack messages
   (nodes/contract/ethernet.py's schema, version 1), with the counters the heartbeat reports. */
#ifndef BRIDGE_H
#define BRIDGE_H
#include <stdint.h>
#include "can1.h"

struct bridge_counters {
    uint32_t bridged;             /* frames and messages passed on, both ways */
    uint32_t can_rejected;        /* frames the DBC does not describe, or of the wrong length */
    uint32_t eth_rejected;        /* messages that do not decode, or are not a command */
    uint32_t eth_unsent;          /* messages lost for want of a transmit buffer */
};

extern struct bridge_counters bridge;

/* a PSoC frame received at `t_can_ns`: its telemetry message to the link */
void bridge_from_can(const struct can_frame *frame, uint64_t t_can_ns);
/* a link message: its command frame to the bus */
void bridge_from_link(const uint8_t *message, uint32_t length);
/* a frame from the link that is not a datagram to the gateway */
void bridge_reject_link(void);
/* MbedHeartbeat on the bus and mbed_heartbeat on the link */
void bridge_heartbeat(uint8_t counter, int ethernet_ok);

#endif
