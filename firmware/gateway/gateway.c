/* The mbed LPC1768 of the AxeBot as bare-metal C: the gateway between the NetPC's Ethernet
   and the PSoC's CAN bus, doing what nodes/mbed/gateway.py does.

   CAN1 at 1 Mbit/s and the Ethernet MAC both receive by interrupt; each frame is bridged in
   its interrupt (bridge.c). TIMER0 interrupts every 100 ms, the DBC's cycle time of
   MbedHeartbeat: the heartbeat goes out on both sides, the first one as soon as the
   gateway is up. The three interrupts share one priority, so none preempts another and the
   bridge's state needs no locking; between them the core sleeps in WFI. The instant a
   received CAN frame carries on the link (`t_can_ns`) is TIMER0's, read first thing in the
   CAN interrupt, in ns from the timer's start in the first instructions of main.

   The core clock is the mbed's 96 MHz (CCLK), the peripherals at CCLK/4 (PCLKSEL's reset
   value). UART0 logs one line when the gateway is up. */
#include "bridge.h"
#include "can1.h"
#include "clock.h"
#include "emac.h"
#include "lpc17xx.h"
#include "uart0.h"
#include "udp.h"

#define CCLK_HZ       96000000u
#define PCLK_HZ       (CCLK_HZ / 4u)
#define HEARTBEAT_MS  100u
#define IRQ_PRIORITY  2u
#define LINK_PORT     5000u

static const struct udp_endpoint gateway = {{0x02, 0, 0, 0, 0, 0x02}, {192, 168, 0, 2}, LINK_PORT};
static const struct udp_endpoint netpc = {{0x02, 0, 0, 0, 0, 0x01}, {192, 168, 0, 1}, LINK_PORT};

static uint8_t counter;
static int link_up;

static void heartbeat(void)
{
    bridge_heartbeat(++counter, link_up);
}

static void can_frame_in(const struct can_frame *frame)
{
    bridge_from_can(frame, clock_ns());
}

static void ethernet_frame_in(const uint8_t *frame, uint32_t size)
{
    uint32_t length;
    const uint8_t *message = udp_payload_of(frame, size, &length);
    if (message)
        bridge_from_link(message, length);
    else
        bridge_reject_link();
}

int main(void)
{
    __asm volatile ("cpsid i");                          /* nothing runs before all is set up */
    clock_init(PCLK_HZ, HEARTBEAT_MS, IRQ_PRIORITY, heartbeat);
    uart0_init(13, 0x10);                                /* 24e6 / (16 * 13) = 115385 baud */
    can1_init(PCLK_HZ, IRQ_PRIORITY, can_frame_in);
    udp_init(&gateway, &netpc);
    enum emac_link link = emac_init(gateway.mac, IRQ_PRIORITY, ethernet_frame_in, bridge_reject_link);
    link_up = link == EMAC_LINK_UP;
    heartbeat();
    __asm volatile ("cpsie i");
    uart0_puts("mbed gateway up: CAN 1 Mbit/s, PHY ");
    uart0_puthex(emac_phy_id());
    uart0_puts(link == EMAC_LINK_UP ? " link up\r\n" : link == EMAC_LINK_DOWN ? " link down\r\n" : " missing\r\n");
    for (;;)
        wfi();
}
