/* CAN1 (UM10360 ch. 16). The bit timing is chosen for 1 Mbit/s: PCLK / (BRP + 1) /
   (TSEG1 + TSEG2 + 3) with 12 time quanta per bit and the sample point after 10 of them
   (83 %). Three transmit buffers take frames as they come; when all three are busy a frame
   waits in a small FIFO, moved into the buffer whose transmit interrupt frees it, so the
   order of the gateway's frames is kept. Everything runs in interrupt context at one
   priority (the caller's contract), so the queue needs no locking. */
#include "can1.h"
#include "lpc17xx.h"

#define BITRATE      1000000u
#define QUANTA       12u                 /* 1 sync + TSEG1 + 1 + TSEG2 + 1 */
#define TSEG1        8u                  /* 9 quanta before the sample point, after sync */
#define TSEG2        1u                  /* 2 after it */
#define SJW          1u
#define QUEUE_LEN    16u

static can1_receiver on_frame;
static struct can_frame queue[QUEUE_LEN];
static uint32_t q_head, q_count, dropped;

void can1_init(uint32_t pclk_hz, uint32_t priority, can1_receiver receiver)
{
    on_frame = receiver;
    PINSEL0 |= 0x5;                                      /* P0.0 RD1, P0.1 TD1 */
    CAN1MOD = 1;                                         /* reset mode while configuring */
    CAN1BTR = (pclk_hz / (BITRATE * QUANTA) - 1u) | (SJW << 14) | (TSEG1 << 16) | (TSEG2 << 20);
    AFMR = 2;                                            /* acceptance filter bypass: every frame */
    CAN1IER = CAN_IER_RIE | CAN_IER_TIE1 | CAN_IER_TIE2 | CAN_IER_TIE3;
    CAN1MOD = 0;
    NVIC_IPR(CAN_IRQn) = (uint8_t)(priority << 3);
    NVIC_ISER0 = 1u << CAN_IRQn;
}

static int free_buffer(void)
{
    uint32_t sr = CAN1SR;
    for (int n = 1; n <= 3; n++)
        if (sr & (CAN_SR_TBS1 << (8 * (n - 1))))
            return n;
    return 0;
}

static void load(int n, const struct can_frame *f)
{
    uint32_t a = 0, b = 0;
    for (int i = 0; i < 4; i++) {
        a |= (uint32_t)f->data[i] << (8 * i);
        b |= (uint32_t)f->data[i + 4] << (8 * i);
    }
    CAN1TFI(n) = (uint32_t)f->dlc << 16 | (f->remote ? CAN_RFS_RTR : 0) | (f->extended ? CAN_RFS_FF : 0);
    CAN1TID(n) = f->id;
    CAN1TDA(n) = a;
    CAN1TDB(n) = b;
    CAN1CMR = 1u | (0x20u << (n - 1));                   /* TR with STBn */
}

static void drain(void)
{
    int n;
    while (q_count && (n = free_buffer()) != 0) {
        load(n, &queue[q_head]);
        q_head = (q_head + 1) % QUEUE_LEN;
        q_count--;
    }
}

int can1_send(const struct can_frame *frame)
{
    int n;
    if (!q_count && (n = free_buffer()) != 0) {
        load(n, frame);
        return 1;
    }
    if (q_count == QUEUE_LEN) {
        dropped++;
        return 0;
    }
    queue[(q_head + q_count) % QUEUE_LEN] = *frame;
    q_count++;
    return 1;
}

uint32_t can1_tx_dropped(void)
{
    return dropped;
}

void CAN_IRQHandler(void)
{
    (void)CAN1ICR;                                       /* reading clears the transmit flags */
    while (CAN1GSR & CAN_GSR_RBS) {
        struct can_frame f;
        uint32_t rfs = CAN1RFS, a = CAN1RDA, b = CAN1RDB;
        f.id = CAN1RID;
        f.dlc = (uint8_t)(rfs >> 16 & 0xF);
        f.remote = (rfs & CAN_RFS_RTR) != 0;
        f.extended = (rfs & CAN_RFS_FF) != 0;
        for (int i = 0; i < 4; i++) {
            f.data[i] = (uint8_t)(a >> (8 * i));
            f.data[i + 4] = (uint8_t)(b >> (8 * i));
        }
        CAN1CMR = CAN_CMR_RRB;
        on_frame(&f);
    }
    drain();
}
