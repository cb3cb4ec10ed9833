/* The LPC17xx Ethernet MAC (UM10360 ch. 10) and the DP83848C PHY over MII management.

   Start-up follows the manual's initialisation order: power the block (PCONP.PCENET), pins
   to the RMII and MDC/MDIO functions, soft resets of the MAC and of the datapaths, MAC
   configuration (pad and CRC appended by the MAC, the maximum frame length, the back-off
   defaults), MII management clock at CCLK/64, the PHY reset and auto-negotiation, the MAC
   set to the negotiated speed and duplex, the station address, the descriptor arrays, the
   receive filter (unicast to the station address, broadcast), the interrupt, and last the
   receive and transmit datapaths enabled.

   The rings sit at fixed places in the first AHB SRAM bank: the RX descriptors, RX status
   (8-byte aligned, two words each), TX descriptors, TX status, then the buffers. Index
   ownership is the manual's: the MAC advances RxProduceIndex and TxConsumeIndex, this
   driver RxConsumeIndex and TxProduceIndex. A bounded poll stands in for each wait on the
   PHY, so a PHY that never answers leaves the gateway running on CAN alone. */
#include "emac.h"
#include "lpc17xx.h"

#define RX_COUNT 4u
#define TX_COUNT 4u
#define POLLS    100000u

#define RX_DESC   ((emac_descriptor_t *)AHB_SRAM0)
#define RX_STAT   ((emac_rx_status_t *)(AHB_SRAM0 + RX_COUNT * 8u))
#define TX_DESC   ((emac_descriptor_t *)(AHB_SRAM0 + RX_COUNT * 16u))
#define TX_STAT   ((emac_tx_status_t *)(AHB_SRAM0 + RX_COUNT * 16u + TX_COUNT * 8u))
#define BUFFERS   (AHB_SRAM0 + 0x100u)
#define RX_BUF(i) ((uint8_t *)(BUFFERS + (i) * EMAC_FRAME_MAX))
#define TX_BUF(i) ((uint8_t *)(BUFFERS + (RX_COUNT + (i)) * EMAC_FRAME_MAX))

/* RangeError (and so Error, their OR) is set for every Ethernet II frame, its type field
   being over 1500: the errors that make a frame bad are these */
#define RINFO_BAD (RINFO_CRC_ERR | RINFO_SYM_ERR | RINFO_LEN_ERR | RINFO_ALIGN_ERR | RINFO_OVERRUN | RINFO_NO_DESCR)

static emac_receiver on_frame;
static emac_rejecter on_bad_frame;
static uint32_t phy_id, overruns;
static int skipping;                  /* inside a frame that spans descriptors */

static int mii_wait(void)
{
    for (uint32_t i = 0; i < POLLS; i++)
        if (!(MIND & MIND_BUSY))
            return 1;
    return 0;
}

static int phy_read(uint32_t reg, uint32_t *value)
{
    MCMD = 0;
    MADR = MADR_PHY(DP83848C_ADDRESS) | MADR_REGISTER(reg);
    MCMD = MCMD_READ;
    int ok = mii_wait();
    MCMD = 0;
    *value = MRDD & 0xFFFFu;
    return ok;
}

static int phy_write(uint32_t reg, uint32_t value)
{
    MCMD = 0;
    MADR = MADR_PHY(DP83848C_ADDRESS) | MADR_REGISTER(reg);
    MWTD = value;
    return mii_wait();
}

/* polls `reg` until (value & mask) == want, bounded */
static int phy_until(uint32_t reg, uint32_t mask, uint32_t want)
{
    uint32_t v;
    for (uint32_t i = 0; i < POLLS; i++)
        if (phy_read(reg, &v) && (v & mask) == want)
            return 1;
    return 0;
}

static enum emac_link phy_init(void)
{
    uint32_t id1, id2, sts;
    if (!phy_write(PHY_BMCR, BMCR_RESET) || !phy_until(PHY_BMCR, BMCR_RESET, 0))
        return EMAC_NO_PHY;
    if (!phy_read(PHY_IDR1, &id1) || !phy_read(PHY_IDR2, &id2))
        return EMAC_NO_PHY;
    phy_id = id1 << 16 | id2;
    if (id1 != DP83848C_ID1 || (id2 & 0xFFF0u) != DP83848C_ID2)
        return EMAC_NO_PHY;
    if (!phy_write(PHY_BMCR, BMCR_AUTONEG_EN | BMCR_RESTART_AUTONEG)
        || !phy_until(PHY_BMSR, BMSR_AUTONEG_COMPLETE, BMSR_AUTONEG_COMPLETE)
        || !phy_until(PHY_STS, PHYSTS_LINK, PHYSTS_LINK) || !phy_read(PHY_STS, &sts))
        return EMAC_LINK_DOWN;
    if (sts & PHYSTS_FULL_DUPLEX) {
        MAC2 |= MAC2_FULL_DUPLEX;
        EMAC_COMMAND |= CMD_FULL_DUPLEX;
        IPGT = IPGT_FULL_DUPLEX;
    } else {
        IPGT = IPGT_HALF_DUPLEX;
    }
    SUPP = sts & PHYSTS_SPEED_10 ? 0 : SUPP_SPEED;
    return EMAC_LINK_UP;
}

static void rings_init(void)
{
    for (uint32_t i = 0; i < RX_COUNT; i++) {
        RX_DESC[i].packet = (uint32_t)RX_BUF(i);
        RX_DESC[i].control = RCTRL_INT | RCTRL_SIZE(EMAC_FRAME_MAX);
        RX_STAT[i].info = 0;
        RX_STAT[i].hash_crc = 0;
    }
    for (uint32_t i = 0; i < TX_COUNT; i++) {
        TX_DESC[i].packet = (uint32_t)TX_BUF(i);
        TX_DESC[i].control = 0;
        TX_STAT[i].info = 0;
    }
    RX_DESCRIPTOR = (uint32_t)RX_DESC;
    RX_STATUS = (uint32_t)RX_STAT;
    RX_DESCRIPTOR_NUMBER = RX_COUNT - 1u;
    RX_CONSUME_INDEX = 0;
    TX_DESCRIPTOR = (uint32_t)TX_DESC;
    TX_STATUS = (uint32_t)TX_STAT;
    TX_DESCRIPTOR_NUMBER = TX_COUNT - 1u;
    TX_PRODUCE_INDEX = 0;
}

enum emac_link emac_init(const uint8_t mac[6], uint32_t priority, emac_receiver receiver, emac_rejecter rejecter)
{
    on_frame = receiver;
    on_bad_frame = rejecter;
    PCONP |= PCONP_PCENET;
    PINSEL2 = 0x50150105u;                       /* P1.0,1,4,8,9,10,14,15: the RMII signals */
    PINSEL3 = (PINSEL3 & ~0xFu) | 0x5u;          /* P1.16 MDC, P1.17 MDIO */
    MAC1 = MAC1_RESET_TX | MAC1_RESET_MCS_TX | MAC1_RESET_RX | MAC1_RESET_MCS_RX | MAC1_SIM_RESET
         | MAC1_SOFT_RESET;
    EMAC_COMMAND = CMD_REG_RESET | CMD_TX_RESET | CMD_RX_RESET;
    MAC1 = 0;
    MAC2 = MAC2_CRC_ENABLE | MAC2_PAD_CRC_ENABLE;
    MAXF = MAXF_DEFAULT;
    CLRT = CLRT_DEFAULT;
    IPGR = IPGR_DEFAULT;
    EMAC_COMMAND = CMD_RMII;
    MCFG = MCFG_CLOCK_SELECT(15) | MCFG_RESET_MII_MGMT;
    MCFG = MCFG_CLOCK_SELECT(15);                /* MDC = CCLK / 64 */
    enum emac_link link = phy_init();
    /* the station address as the LPC17xx drivers in use write it (NuttX, LPCOpen, mbed) */
    SA0 = (uint32_t)mac[5] << 8 | mac[4];
    SA1 = (uint32_t)mac[3] << 8 | mac[2];
    SA2 = (uint32_t)mac[1] << 8 | mac[0];
    rings_init();
    RX_FILTER_CTRL = RFC_PERFECT_EN | RFC_BROADCAST_EN;
    EMAC_INT_CLEAR = 0xFFFFu;
    EMAC_INT_ENABLE = INT_RX_DONE | INT_RX_OVERRUN;
    NVIC_IPR(ENET_IRQn) = (uint8_t)(priority << 3);
    NVIC_ISER0 = 1u << ENET_IRQn;
    EMAC_COMMAND |= CMD_RX_ENABLE | CMD_TX_ENABLE;
    MAC1 |= MAC1_RECEIVE_ENABLE;
    return link;
}

uint8_t *emac_tx_buffer(void)
{
    uint32_t produce = TX_PRODUCE_INDEX;
    if ((produce + 1u) % TX_COUNT == TX_CONSUME_INDEX)
        return 0;
    return TX_BUF(produce);
}

void emac_tx_send(uint32_t size)
{
    uint32_t produce = TX_PRODUCE_INDEX;
    TX_DESC[produce].control = TCTRL_LAST | TCTRL_SIZE(size);
    TX_PRODUCE_INDEX = (produce + 1u) % TX_COUNT;
}

uint32_t emac_phy_id(void)
{
    return phy_id;
}

uint32_t emac_rx_overruns(void)
{
    return overruns;
}

void ENET_IRQHandler(void)
{
    uint32_t status = EMAC_INT_STATUS;
    EMAC_INT_CLEAR = status;
    if (status & INT_RX_OVERRUN)
        overruns++;
    uint32_t consume = RX_CONSUME_INDEX;
    while (consume != RX_PRODUCE_INDEX) {
        uint32_t info = RX_STAT[consume].info;
        if (skipping || !(info & RINFO_LAST_FLAG) || (info & RINFO_BAD)) {
            if (!skipping)
                on_bad_frame();
            skipping = !(info & RINFO_LAST_FLAG);
        } else {
            on_frame(RX_BUF(consume), RINFO_SIZE(info));
        }
        consume = (consume + 1u) % RX_COUNT;
        RX_CONSUME_INDEX = consume;
    }
}
