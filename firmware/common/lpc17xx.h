/* The LPC17xx registers the project's firmware uses (NXP UM10360), and the Cortex-M3's
   System Control Space (ARM DDI 0403, B3.2-B3.4). */
#ifndef LPC17XX_H
#define LPC17XX_H
#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(addr))

/* system control (UM10360 ch. 4) */
#define PCLKSEL0   REG(0x400FC1A8)
#define PCONP      REG(0x400FC0C4)
#define PINSEL0    REG(0x4002C000)

/* UART0 (ch. 14) */
#define U0RBR_THR  REG(0x4000C000)
#define U0DLL      REG(0x4000C000)
#define U0DLM      REG(0x4000C004)
#define U0FCR      REG(0x4000C008)
#define U0LCR      REG(0x4000C00C)
#define U0LSR      REG(0x4000C014)
#define U0FDR      REG(0x4000C028)
#define LSR_THRE   (1u << 5)

/* timers (ch. 21) */
#define T0IR       REG(0x40004000)
#define T0TCR      REG(0x40004004)
#define T0TC       REG(0x40004008)
#define T0PR       REG(0x4000400C)
#define T0MCR      REG(0x40004014)
#define T0MR0      REG(0x40004018)
#define T_MCR_MR0I 1u
#define T_MCR_MR0R 2u

/* GPIO (ch. 9) */
#define FIO1DIR    REG(0x2009C020)
#define FIO1SET    REG(0x2009C038)
#define FIO1CLR    REG(0x2009C03C)

/* CAN1 and the acceptance filter (ch. 16) */
#define AFMR       REG(0x4003C000)
#define CAN1MOD    REG(0x40044000)
#define CAN1CMR    REG(0x40044004)
#define CAN1GSR    REG(0x40044008)
#define CAN1ICR    REG(0x4004400C)
#define CAN1IER    REG(0x40044010)
#define CAN1BTR    REG(0x40044014)
#define CAN1SR     REG(0x4004401C)
#define CAN1RFS    REG(0x40044020)
#define CAN1RID    REG(0x40044024)
#define CAN1RDA    REG(0x40044028)
#define CAN1RDB    REG(0x4004402C)
#define CAN1TFI1   REG(0x40044030)
#define CAN1TID1   REG(0x40044034)
#define CAN1TDA1   REG(0x40044038)
#define CAN1TDB1   REG(0x4004403C)
/* transmit buffer n (1-3): TFIn, TIDn, TDAn, TDBn, 0x10 bytes apart from TFI1 */
#define CAN1TFI(n) REG(0x40044030 + 0x10 * ((n) - 1))
#define CAN1TID(n) REG(0x40044034 + 0x10 * ((n) - 1))
#define CAN1TDA(n) REG(0x40044038 + 0x10 * ((n) - 1))
#define CAN1TDB(n) REG(0x4004403C + 0x10 * ((n) - 1))
#define CAN_GSR_RBS 1u
#define CAN_RFS_RTR (1u << 30)
#define CAN_RFS_FF  (1u << 31)
#define CAN_IER_RIE 1u
#define CAN_IER_TIE1 (1u << 1)
#define CAN_IER_TIE2 (1u << 9)
#define CAN_IER_TIE3 (1u << 10)
#define CAN_SR_TBS1 (1u << 2)
#define CAN_CMR_TR_STB1 0x21u
#define CAN_CMR_RRB 0x04u

/* Ethernet MAC (ch. 10: its register map and register descriptions). The
   descriptors, status words and buffers live in the AHB SRAM (0x2007C000, 2 x 16 KB). */
#define EMAC_BASE  0x50000000u
#define MAC1       REG(0x50000000)
#define MAC2       REG(0x50000004)
#define IPGT       REG(0x50000008)
#define IPGR       REG(0x5000000C)
#define CLRT       REG(0x50000010)
#define MAXF       REG(0x50000014)
#define SUPP       REG(0x50000018)
#define TEST       REG(0x5000001C)
#define MCFG       REG(0x50000020)
#define MCMD       REG(0x50000024)
#define MADR       REG(0x50000028)
#define MWTD       REG(0x5000002C)
#define MRDD       REG(0x50000030)
#define MIND       REG(0x50000034)
#define SA0        REG(0x50000040)
#define SA1        REG(0x50000044)
#define SA2        REG(0x50000048)
#define EMAC_COMMAND        REG(0x50000100)
#define EMAC_STATUS         REG(0x50000104)
#define RX_DESCRIPTOR       REG(0x50000108)
#define RX_STATUS           REG(0x5000010C)
#define RX_DESCRIPTOR_NUMBER REG(0x50000110)
#define RX_PRODUCE_INDEX    REG(0x50000114)
#define RX_CONSUME_INDEX    REG(0x50000118)
#define TX_DESCRIPTOR       REG(0x5000011C)
#define TX_STATUS           REG(0x50000120)
#define TX_DESCRIPTOR_NUMBER REG(0x50000124)
#define TX_PRODUCE_INDEX    REG(0x50000128)
#define TX_CONSUME_INDEX    REG(0x5000012C)
#define TSV0       REG(0x50000158)
#define TSV1       REG(0x5000015C)
#define RSV        REG(0x50000160)
#define FLOW_CONTROL_COUNTER REG(0x50000170)
#define FLOW_CONTROL_STATUS REG(0x50000174)
#define RX_FILTER_CTRL      REG(0x50000200)
#define RX_FILTER_WOL_STATUS REG(0x50000204)
#define RX_FILTER_WOL_CLEAR REG(0x50000208)
#define HASH_FILTER_L       REG(0x50000210)
#define HASH_FILTER_H       REG(0x50000214)
#define EMAC_INT_STATUS     REG(0x50000FE0)
#define EMAC_INT_ENABLE     REG(0x50000FE4)
#define EMAC_INT_CLEAR      REG(0x50000FE8)
#define EMAC_INT_SET        REG(0x50000FEC)
#define EMAC_POWER_DOWN     REG(0x50000FF4)

#define PCONP_PCENET        (1u << 30)
#define PINSEL2    REG(0x4002C008)
#define PINSEL3    REG(0x4002C00C)

/* MAC1 */
#define MAC1_RECEIVE_ENABLE (1u << 0)
#define MAC1_PASS_ALL_FRAMES (1u << 1)
#define MAC1_RX_FLOW_CONTROL (1u << 2)
#define MAC1_TX_FLOW_CONTROL (1u << 3)
#define MAC1_LOOPBACK       (1u << 4)
#define MAC1_RESET_TX       (1u << 8)
#define MAC1_RESET_MCS_TX   (1u << 9)
#define MAC1_RESET_RX       (1u << 10)
#define MAC1_RESET_MCS_RX   (1u << 11)
#define MAC1_SIM_RESET      (1u << 14)
#define MAC1_SOFT_RESET     (1u << 15)
/* MAC2 */
#define MAC2_FULL_DUPLEX    (1u << 0)
#define MAC2_FRAME_LENGTH_CHECKING (1u << 1)
#define MAC2_HUGE_FRAME_ENABLE (1u << 2)
#define MAC2_DELAYED_CRC    (1u << 3)
#define MAC2_CRC_ENABLE     (1u << 4)
#define MAC2_PAD_CRC_ENABLE (1u << 5)
#define MAC2_VLAN_PAD_ENABLE (1u << 6)
#define MAC2_AUTO_DETECT_PAD_ENABLE (1u << 7)
#define MAC2_PURE_PREAMBLE_ENFORCEMENT (1u << 8)
#define MAC2_LONG_PREAMBLE_ENFORCEMENT (1u << 9)
#define MAC2_NO_BACKOFF     (1u << 12)
#define MAC2_BACK_PRESSURE  (1u << 13)
#define MAC2_EXCESS_DEFER   (1u << 14)
/* IPGT, IPGR, CLRT, MAXF recommended values */
#define IPGT_FULL_DUPLEX    0x15u
#define IPGT_HALF_DUPLEX    0x12u
#define IPGR_DEFAULT        0x0C12u
#define CLRT_DEFAULT        0x370Fu
#define MAXF_DEFAULT        0x0600u
/* SUPP */
#define SUPP_SPEED          (1u << 8)
/* MCFG */
#define MCFG_SCAN_INCREMENT (1u << 0)
#define MCFG_SUPPRESS_PREAMBLE (1u << 1)
#define MCFG_CLOCK_SELECT(n) (((n) & 0xFu) << 2)
#define MCFG_RESET_MII_MGMT (1u << 15)
/* MCMD */
#define MCMD_READ           (1u << 0)
#define MCMD_SCAN           (1u << 1)
/* MADR */
#define MADR_REGISTER(r)    ((r) & 0x1Fu)
#define MADR_PHY(p)         (((p) & 0x1Fu) << 8)
/* MIND */
#define MIND_BUSY           (1u << 0)
#define MIND_SCANNING       (1u << 1)
#define MIND_NOT_VALID      (1u << 2)
#define MIND_MII_LINK_FAIL  (1u << 3)
/* Command */
#define CMD_RX_ENABLE       (1u << 0)
#define CMD_TX_ENABLE       (1u << 1)
#define CMD_REG_RESET       (1u << 3)
#define CMD_TX_RESET        (1u << 4)
#define CMD_RX_RESET        (1u << 5)
#define CMD_PASS_RUNT_FRAME (1u << 6)
#define CMD_PASS_RX_FILTER  (1u << 7)
#define CMD_TX_FLOW_CONTROL (1u << 8)
#define CMD_RMII            (1u << 9)
#define CMD_FULL_DUPLEX     (1u << 10)
/* Status */
#define STATUS_RX           (1u << 0)
#define STATUS_TX           (1u << 1)
/* RxFilterCtrl */
#define RFC_UNICAST_EN      (1u << 0)
#define RFC_BROADCAST_EN    (1u << 1)
#define RFC_MULTICAST_EN    (1u << 2)
#define RFC_UNICAST_HASH_EN (1u << 3)
#define RFC_MULTICAST_HASH_EN (1u << 4)
#define RFC_PERFECT_EN      (1u << 5)
#define RFC_MAGIC_PACKET_EN_WOL (1u << 12)
#define RFC_RX_FILTER_EN_WOL (1u << 13)
/* IntStatus / IntEnable / IntClear / IntSet */
#define INT_RX_OVERRUN      (1u << 0)
#define INT_RX_ERROR        (1u << 1)
#define INT_RX_FINISHED     (1u << 2)
#define INT_RX_DONE         (1u << 3)
#define INT_TX_UNDERRUN     (1u << 4)
#define INT_TX_ERROR        (1u << 5)
#define INT_TX_FINISHED     (1u << 6)
#define INT_TX_DONE         (1u << 7)
#define INT_SOFT_INT        (1u << 12)
#define INT_WAKEUP          (1u << 13)
/* PowerDown */
#define POWER_DOWN_MACAHB   (1u << 31)

/* Descriptors and status words (ch. 10, the descriptor and status formats). Each is two words in
   memory, the arrays of RxDescriptorNumber+1 / TxDescriptorNumber+1 entries. */
typedef struct { volatile uint32_t packet; volatile uint32_t control; } emac_descriptor_t;
typedef struct { volatile uint32_t info; volatile uint32_t hash_crc; } emac_rx_status_t;
typedef struct { volatile uint32_t info; } emac_tx_status_t;
/* RX descriptor Control */
#define RCTRL_SIZE(bytes)   (((bytes) - 1u) & 0x7FFu)
#define RCTRL_INT           (1u << 31)
/* RX StatusInfo */
#define RINFO_SIZE(info)    (((info) & 0x7FFu) + 1u)
#define RINFO_CTRL_FRAME    (1u << 18)
#define RINFO_VLAN          (1u << 19)
#define RINFO_FAIL_FILT     (1u << 20)
#define RINFO_MCAST         (1u << 21)
#define RINFO_BCAST         (1u << 22)
#define RINFO_CRC_ERR       (1u << 23)
#define RINFO_SYM_ERR       (1u << 24)
#define RINFO_LEN_ERR       (1u << 25)
#define RINFO_RANGE_ERR     (1u << 26)
#define RINFO_ALIGN_ERR     (1u << 27)
#define RINFO_OVERRUN       (1u << 28)
#define RINFO_NO_DESCR      (1u << 29)
#define RINFO_LAST_FLAG     (1u << 30)
#define RINFO_ERR           (1u << 31)
/* TX descriptor Control */
#define TCTRL_SIZE(bytes)   (((bytes) - 1u) & 0x7FFu)
#define TCTRL_OVERRIDE      (1u << 26)
#define TCTRL_HUGE          (1u << 27)
#define TCTRL_PAD           (1u << 28)
#define TCTRL_CRC           (1u << 29)
#define TCTRL_LAST          (1u << 30)
#define TCTRL_INT           (1u << 31)
/* TX StatusInfo */
#define TINFO_COL_CNT(info) (((info) >> 21) & 0xFu)
#define TINFO_DEFER         (1u << 25)
#define TINFO_EXCESS_DEF    (1u << 26)
#define TINFO_EXCESS_COL    (1u << 27)
#define TINFO_LATE_COL      (1u << 28)
#define TINFO_UNDERRUN      (1u << 29)
#define TINFO_NO_DESCR      (1u << 30)
#define TINFO_ERR           (1u << 31)

/* AHB SRAM (the memory map of ch. 2): the EMAC's DMA reaches it */
#define AHB_SRAM0  0x2007C000u
#define AHB_SRAM1  0x20080000u

/* The DP83848C PHY on MII management (Texas Instruments DP83848C data sheet, register block):
   the mbed LPC1768 wires it at PHY address 1. */
#define DP83848C_ADDRESS    1u
#define PHY_BMCR            0x00u
#define PHY_BMSR            0x01u
#define PHY_IDR1            0x02u
#define PHY_IDR2            0x03u
#define PHY_ANAR            0x04u
#define PHY_ANLPAR          0x05u
#define PHY_ANER            0x06u
#define PHY_STS             0x10u
#define DP83848C_ID1        0x2000u
#define DP83848C_ID2        0x5C90u
#define BMCR_RESET          (1u << 15)
#define BMCR_LOOPBACK       (1u << 14)
#define BMCR_SPEED_100      (1u << 13)
#define BMCR_AUTONEG_EN     (1u << 12)
#define BMCR_POWER_DOWN     (1u << 11)
#define BMCR_RESTART_AUTONEG (1u << 9)
#define BMCR_FULL_DUPLEX    (1u << 8)
#define BMSR_AUTONEG_COMPLETE (1u << 5)
#define BMSR_LINK_STATUS    (1u << 2)
#define PHYSTS_LINK         (1u << 0)
#define PHYSTS_SPEED_10     (1u << 1)
#define PHYSTS_FULL_DUPLEX  (1u << 2)

/* Cortex-M3 System Control Space */
#define SYST_CSR   REG(0xE000E010)
#define SYST_RVR   REG(0xE000E014)
#define SYST_CVR   REG(0xE000E018)
#define NVIC_ISER0 REG(0xE000E100)
#define NVIC_ISPR0 REG(0xE000E200)
#define NVIC_IPR(n) (*(volatile uint8_t *)(0xE000E400 + (n)))
#define SCB_SHPR3  REG(0xE000ED20)

#define TIMER0_IRQn 1
#define CAN_IRQn 25
#define ENET_IRQn 28

static inline void wfi(void) { __asm volatile ("wfi"); }
#endif
