/* The LPC17xx Ethernet MAC (UM10360 ch. 10) with its DP83848C PHY, as the gateway uses it:
   descriptor rings in the AHB SRAM, receive by interrupt, transmit by the produce index. */
#ifndef EMAC_H
#define EMAC_H
#include <stdint.h>

#define EMAC_FRAME_MAX 1536u              /* each descriptor's buffer: a whole frame */

/* called from the Ethernet interrupt for each frame received whole and without error */
typedef void (*emac_receiver)(const uint8_t *frame, uint32_t size);
/* ... and for each one the MAC marked as bad or that spans descriptors */
typedef void (*emac_rejecter)(void);

enum emac_link { EMAC_NO_PHY = 0, EMAC_LINK_DOWN = 1, EMAC_LINK_UP = 2 };

/* PHY and MAC up (station address `mac`), the interrupt at `priority`; the link state */
enum emac_link emac_init(const uint8_t mac[6], uint32_t priority, emac_receiver receiver, emac_rejecter rejecter);
/* the next transmit buffer (EMAC_FRAME_MAX bytes), or 0 when the ring is full */
uint8_t *emac_tx_buffer(void);
/* hands the buffer emac_tx_buffer gave over to the MAC: `size` bytes, without the FCS */
void emac_tx_send(uint32_t size);
uint32_t emac_phy_id(void);
uint32_t emac_rx_overruns(void);

#endif
