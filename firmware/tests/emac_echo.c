/* An Ethernet echo on the LPC1768's EMAC (UM10360 ch. 10): the PHY brought up over MII
   management (a DP83848C at address 1: reset, identified, link, speed and duplex read),
   the MAC in RMII at 100 Mbit/s, eight receive descriptors of 128-byte buffers and eight
   transmit descriptors in the AHB SRAM. Receive is by interrupt (RxDoneInt on every
   descriptor); each UDP datagram received, gathered over its fragments up to LastFrag, is
   sent back to its sender with its payload reversed, from the UDP length field (the
   buffer also holds the FCS); a payload starting with '?' is answered to UDP port 5001
   instead, a datagram the link does not carry; one starting with '!' is answered from a
   descriptor without Last (a chain the hardware cannot finish), one starting with '#' from
   a buffer in the local SRAM (out of the EMAC's DMA reach). GPIO P1.18 goes high when the
   link is up, P1.20 on every entry to the ENET handler, P1.21 while a transmit completion
   (TxDoneInt) is handled.
   The counters are read by the test from the symbols. */
#include "lpc17xx.h"

#define RX_N     8u
#define RX_BUF   128u
#define TX_N     8u
#define TX_BUF   1536u
#define FRAME_MAX 1536u

#define RX_DESC  ((emac_descriptor_t *)AHB_SRAM0)
#define RX_STAT  ((emac_rx_status_t *)(AHB_SRAM0 + 8u * RX_N))
#define TX_DESC  ((emac_descriptor_t *)(AHB_SRAM0 + 16u * RX_N))
#define TX_STAT  ((emac_tx_status_t *)(AHB_SRAM0 + 16u * RX_N + 8u * TX_N))
#define RX_BUFS  ((uint8_t *)(AHB_SRAM0 + 0x400u))
#define TX_BUFS  ((uint8_t *)AHB_SRAM1)

#define PIN_LINK  (1u << 18)
#define PIN_ENTRY (1u << 20)
#define PIN_TXDONE (1u << 21)

static const uint8_t mac[6] = {0x02, 0x00, 0x00, 0x00, 0x00, 0x02};
volatile uint32_t phy_id, phy_status, echoed, rx_overruns, rx_finished, rx_errors, tx_done, tx_errors, bad_frames;
static uint8_t frame[FRAME_MAX];
static uint32_t frame_len;

static uint16_t phy_read(uint32_t reg)
{
    MADR = MADR_PHY(DP83848C_ADDRESS) | MADR_REGISTER(reg);
    MCMD = MCMD_READ;
    while (MIND & MIND_BUSY) { }
    MCMD = 0;
    return (uint16_t)MRDD;
}

static void phy_write(uint32_t reg, uint16_t value)
{
    MCMD = 0;
    MADR = MADR_PHY(DP83848C_ADDRESS) | MADR_REGISTER(reg);
    MWTD = value;
    while (MIND & MIND_BUSY) { }
}

static int emac_init(void)
{
    PCONP |= PCONP_PCENET;
    PINSEL2 = 0x50150105u;                       /* P1.0,1,4,8,9,10,14,15: ENET (RMII) */
    PINSEL3 = (PINSEL3 & ~0xFu) | 0x5u;          /* P1.16 MDC, P1.17 MDIO */
    MAC1 = MAC1_RESET_TX | MAC1_RESET_MCS_TX | MAC1_RESET_RX | MAC1_RESET_MCS_RX | MAC1_SIM_RESET | MAC1_SOFT_RESET;
    EMAC_COMMAND = CMD_REG_RESET | CMD_TX_RESET | CMD_RX_RESET;
    MAC1 = 0;
    MAC2 = MAC2_CRC_ENABLE | MAC2_PAD_CRC_ENABLE;
    MAXF = MAXF_DEFAULT;
    CLRT = CLRT_DEFAULT;
    IPGR = IPGR_DEFAULT;
    EMAC_COMMAND = CMD_RMII | CMD_PASS_RUNT_FRAME;
    MCFG = MCFG_CLOCK_SELECT(7) | MCFG_RESET_MII_MGMT;
    MCFG = MCFG_CLOCK_SELECT(7);

    phy_write(PHY_BMCR, BMCR_RESET);
    for (int i = 0; phy_read(PHY_BMCR) & BMCR_RESET; i++)
        if (i > 1000) return -1;
    phy_id = (uint32_t)phy_read(PHY_IDR1) << 16 | phy_read(PHY_IDR2);
    if (phy_id != ((DP83848C_ID1 << 16) | DP83848C_ID2)) return -2;
    phy_write(PHY_BMCR, BMCR_AUTONEG_EN | BMCR_RESTART_AUTONEG);
    for (int i = 0; !(phy_read(PHY_BMSR) & BMSR_AUTONEG_COMPLETE); i++)
        if (i > 100000) return -3;
    phy_status = phy_read(PHY_STS);
    if (!(phy_status & PHYSTS_LINK)) return -4;
    if (phy_status & PHYSTS_FULL_DUPLEX) {
        MAC2 |= MAC2_FULL_DUPLEX;
        EMAC_COMMAND |= CMD_FULL_DUPLEX;
        IPGT = IPGT_FULL_DUPLEX;
    } else {
        IPGT = IPGT_HALF_DUPLEX;
    }
    SUPP = (phy_status & PHYSTS_SPEED_10) ? 0 : SUPP_SPEED;

    SA0 = (uint32_t)mac[5] << 8 | mac[4];
    SA1 = (uint32_t)mac[3] << 8 | mac[2];
    SA2 = (uint32_t)mac[1] << 8 | mac[0];

    for (uint32_t i = 0; i < RX_N; i++) {
        RX_DESC[i].packet = (uint32_t)(RX_BUFS + i * RX_BUF);
        RX_DESC[i].control = RCTRL_INT | RCTRL_SIZE(RX_BUF);
        RX_STAT[i].info = 0;
        RX_STAT[i].hash_crc = 0;
    }
    RX_DESCRIPTOR = (uint32_t)RX_DESC;
    RX_STATUS = (uint32_t)RX_STAT;
    RX_DESCRIPTOR_NUMBER = RX_N - 1;
    RX_CONSUME_INDEX = 0;
    for (uint32_t i = 0; i < TX_N; i++) {
        TX_DESC[i].packet = (uint32_t)(TX_BUFS + i * TX_BUF);
        TX_DESC[i].control = 0;
        TX_STAT[i].info = 0;
    }
    TX_DESCRIPTOR = (uint32_t)TX_DESC;
    TX_STATUS = (uint32_t)TX_STAT;
    TX_DESCRIPTOR_NUMBER = TX_N - 1;
    TX_PRODUCE_INDEX = 0;

    RX_FILTER_CTRL = RFC_PERFECT_EN | RFC_BROADCAST_EN;
    EMAC_INT_CLEAR = 0xFFFFu;
    EMAC_INT_ENABLE = INT_RX_DONE | INT_RX_OVERRUN | INT_RX_FINISHED | INT_RX_ERROR | INT_TX_DONE | INT_TX_ERROR;
    EMAC_COMMAND |= CMD_RX_ENABLE | CMD_TX_ENABLE;
    MAC1 |= MAC1_RECEIVE_ENABLE;
    return 0;
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] << 8 | p[1]); }
static void put16(uint8_t *p, uint32_t v) { p[0] = (uint8_t)(v >> 8); p[1] = (uint8_t)v; }

static uint16_t ip_checksum(const uint8_t *p)
{
    uint32_t sum = 0;
    for (int i = 0; i < 20; i += 2) sum += get16(p + i);
    while (sum >> 16) sum = (sum & 0xFFFFu) + (sum >> 16);
    return (uint16_t)~sum;
}

/* The reply: addresses and ports swapped, the payload reversed, checksums made again. */
static void echo(void)
{
    if (frame_len < 42 || get16(frame + 12) != 0x0800 || frame[14] != 0x45 || frame[23] != 17) {
        bad_frames++;
        return;
    }
    uint32_t udp_len = get16(frame + 38);
    if (udp_len < 8 || 42 + udp_len - 8 > frame_len) {
        bad_frames++;
        return;
    }
    uint32_t index = TX_PRODUCE_INDEX, next = (index + 1) % TX_N;
    if (next == TX_CONSUME_INDEX) {          /* every transmit descriptor still busy */
        bad_frames++;
        return;
    }
    uint8_t *out = (uint8_t *)TX_DESC[index].packet;
    for (int i = 0; i < 6; i++) {
        out[i] = frame[6 + i];
        out[6 + i] = mac[i];
    }
    put16(out + 12, 0x0800);
    uint8_t *ip = out + 14;
    for (int i = 0; i < 20; i++) ip[i] = frame[14 + i];
    for (int i = 0; i < 4; i++) {
        ip[12 + i] = frame[30 + i];
        ip[16 + i] = frame[26 + i];
    }
    ip[8] = 64;
    put16(ip + 10, 0);
    put16(ip + 10, ip_checksum(ip));
    uint8_t *udp = ip + 20;
    put16(udp, get16(frame + 36));
    put16(udp + 2, get16(frame + 34) + (frame[42] == '?' ? 1u : 0u));
    put16(udp + 4, udp_len);
    put16(udp + 6, 0);
    uint32_t n = udp_len - 8;
    for (uint32_t i = 0; i < n; i++) udp[8 + i] = frame[42 + n - 1 - i];
    TX_DESC[index].control = TCTRL_INT | (frame[42] == '!' ? 0u : TCTRL_LAST) | TCTRL_SIZE(42 + n);
    if (frame[42] == '#') TX_DESC[index].packet = (uint32_t)frame;
    TX_PRODUCE_INDEX = next;
    TX_DESC[index].packet = (uint32_t)out;
    echoed++;
}

void ENET_IRQHandler(void)
{
    FIO1SET = PIN_ENTRY;
    uint32_t status = EMAC_INT_STATUS;
    EMAC_INT_CLEAR = status;
    if (status & INT_RX_OVERRUN) rx_overruns++;
    if (status & INT_RX_FINISHED) rx_finished++;
    if (status & INT_RX_ERROR) rx_errors++;
    if (status & INT_TX_ERROR) tx_errors++;
    if (status & INT_TX_DONE) {
        FIO1SET = PIN_TXDONE;
        tx_done++;
        FIO1CLR = PIN_TXDONE;
    }
    uint32_t index = RX_CONSUME_INDEX;
    while (index != RX_PRODUCE_INDEX) {
        uint32_t info = RX_STAT[index].info;
        uint32_t size = RINFO_SIZE(info);
        const uint8_t *buf = (const uint8_t *)RX_DESC[index].packet;
        for (uint32_t i = 0; i < size && frame_len < FRAME_MAX; i++) frame[frame_len++] = buf[i];
        index = (index + 1) % RX_N;
        RX_CONSUME_INDEX = index;
        if (info & RINFO_LAST_FLAG) {
            if (info & RINFO_NO_DESCR) bad_frames++;
            else echo();
            frame_len = 0;
        }
    }
    FIO1CLR = PIN_ENTRY;
}

int main(void)
{
    FIO1DIR = PIN_LINK | PIN_ENTRY | PIN_TXDONE;
    if (emac_init() != 0) {
        for (;;) { }
    }
    FIO1SET = PIN_LINK;
    NVIC_ISER0 = 1u << ENET_IRQn;
    for (;;) wfi();
}
