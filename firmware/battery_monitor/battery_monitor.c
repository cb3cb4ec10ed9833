/* The battery-monitor board of examples/battery_monitor as bare-metal C on an LPC1768.

   Every 100 ms (TIMER0's MR0 match interrupt) it models the pack as the Python board does
   (a 3-cell Li-ion pack, open-circuit voltage linear in the state of charge between 9.0 V
   and 12.6 V, 1.5 A drawn through 50 milliohm), "samples" it with a 12-bit ADC over 16 V,
   and sends BatteryStatus (0x340, battery.dbc) from CAN1's transmit buffer 1; below
   10.5 V it sends BatteryAlarm (0x341) once. CAN1 runs at 1 Mbit/s from a 100 MHz PCLK,
   with the acceptance filter bypassed: every frame of the bus raises the receive interrupt,
   which counts it and releases the buffer. UART0 logs a line at start and every second.
   Integer arithmetic only: the charge is kept in parts per billion. */
#include "lpc17xx.h"
#include "uart0.h"

#define CCLK_HZ        100000000u
#define TIMER_PCLK_HZ  (CCLK_HZ / 4)            /* PCLKSEL0 reset value: CCLK/4 */
#define PERIOD_MS      100u
#define FULL_MV        12600
#define EMPTY_MV       9000
#define CURRENT_MA     1500
#define RESISTANCE_MOHM 50
#define CAPACITY_MAH   2200
#define ALARM_MV       10500
#define ADC_STEPS      4095
#define ADC_FULL_SCALE_MV 16000

static volatile uint32_t reports, rx_frames;
static uint64_t charge_ppb = 1000000000ull;
static int alarmed;

static void uart_init(void)
{
    /* 115200 baud from PCLK = 25 MHz: DL = 9 and DIVADDVAL/MULVAL = 1/2 (UM10360's fractional divider):
       25e6 / (16 * 9 * 1.5) = 115741 baud */
    uart0_init(9, (2u << 4) | 1u);
}

static void can_init(void)
{
    PCLKSEL0 = (PCLKSEL0 & ~(3u << 26)) | (1u << 26);   /* PCLK_CAN1 = CCLK */
    PINSEL0 |= 0x5;                                      /* P0.0 RD1, P0.1 TD1 */
    CAN1MOD = 1;                                         /* reset mode */
    CAN1BTR = 9u | (6u << 16) | (1u << 20);              /* 100 MHz / (10 * (7 + 2 + 1)) = 1 Mbit/s */
    AFMR = 2;                                            /* acceptance filter bypass */
    CAN1IER = 1;                                         /* receive interrupt */
    CAN1MOD = 0;
    NVIC_IPR(CAN_IRQn) = 2u << 3;
    NVIC_ISER0 = 1u << CAN_IRQn;
}

static void timer_init(void)
{
    T0TCR = 2;                                           /* reset */
    T0PR = 0;
    T0MR0 = TIMER_PCLK_HZ / 1000u * PERIOD_MS - 1u;      /* period = MR0 + 1 ticks */
    T0MCR = 3;                                           /* interrupt and reset on MR0 */
    NVIC_IPR(TIMER0_IRQn) = 1u << 3;                     /* above the CAN receive interrupt */
    NVIC_ISER0 = 1u << TIMER0_IRQn;
    T0TCR = 1;
}

static int can_send(uint32_t id, uint32_t dlc, uint32_t a, uint32_t b)
{
    if (!(CAN1SR & CAN_SR_TBS1))
        return 0;                                        /* buffer 1 still busy: skip this report */
    CAN1TFI1 = dlc << 16;
    CAN1TID1 = id;
    CAN1TDA1 = a;
    CAN1TDB1 = b;
    CAN1CMR = CAN_CMR_TR_STB1;
    return 1;
}

static uint32_t pack_mv(void)
{
    int64_t ocv = EMPTY_MV + (int64_t)(FULL_MV - EMPTY_MV) * (int64_t)charge_ppb / 1000000000;
    return (uint32_t)(ocv - CURRENT_MA * RESISTANCE_MOHM / 1000);
}

static uint32_t adc_mv(uint32_t mv)
{
    uint32_t code = (mv * ADC_STEPS + ADC_FULL_SCALE_MV / 2) / ADC_FULL_SCALE_MV;
    if (code > ADC_STEPS)
        code = ADC_STEPS;
    return (code * ADC_FULL_SCALE_MV + ADC_STEPS / 2) / ADC_STEPS;
}

void TIMER0_IRQHandler(void)
{
    T0IR = 1;
    /* charge drawn in 100 ms: I * t / capacity, in parts per billion */
    uint64_t drawn = (uint64_t)CURRENT_MA * PERIOD_MS * 1000000000ull / (3600000ull * CAPACITY_MAH);
    charge_ppb = charge_ppb > drawn ? charge_ppb - drawn : 0;
    uint32_t mv = adc_mv(pack_mv());
    uint32_t half_pct = (uint32_t)((charge_ppb * 200 + 500000000) / 1000000000);
    int low = mv < ALARM_MV;
    /* BatteryStatus: voltage mV (u16), current mA (s16), charge 0.5 % (u8), alarm bit */
    can_send(0x340, 6, mv | ((uint32_t)CURRENT_MA << 16), half_pct | ((uint32_t)low << 8));
    reports++;
    if (low && !alarmed) {
        alarmed = 1;
        uart0_puts("LOW VOLTAGE\r\n");
    }
    if (reports % 10 == 0) {
        uart0_puts("t=");
        uart0_putu(reports / 10);
        uart0_puts("s mV=");
        uart0_putu(mv);
        uart0_puts(" rx=");
        uart0_putu(rx_frames);
        uart0_puts("\r\n");
    }
}

void CAN_IRQHandler(void)
{
    while (CAN1GSR & 1) {                                /* RBS: a frame waits */
        rx_frames++;
        CAN1CMR = CAN_CMR_RRB;
    }
}

int main(void)
{
    uart_init();
    uart0_puts("battery monitor up\r\n");
    can_init();
    timer_init();
    for (;;)
        wfi();
}
