/* CAN1 of the LPC17xx (UM10360 ch. 16) as the gateway uses it: every frame of the bus
   received by interrupt (acceptance filter bypassed), frames sent from the three transmit
   buffers with a software queue behind them. */
#ifndef CAN1_H
#define CAN1_H
#include <stdint.h>

struct can_frame {
    uint32_t id;
    uint8_t dlc;
    uint8_t extended, remote;
    uint8_t data[8];
};

/* called from the CAN interrupt for each frame received */
typedef void (*can1_receiver)(const struct can_frame *frame);

/* 1 Mbit/s from PCLK = CCLK/4; the interrupt at `priority` (NVIC priority level) */
void can1_init(uint32_t pclk_hz, uint32_t priority, can1_receiver receiver);
/* into a free transmit buffer now, else queued for the next one to free; 0 when the queue is full */
int can1_send(const struct can_frame *frame);
uint32_t can1_tx_dropped(void);

#endif
