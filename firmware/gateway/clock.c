/* TIMER0 (UM10360 ch. 21): MR0 interrupts and resets TC, so TC runs 0..MR0 in each period.
   A match whose interrupt has not run yet (the caller is an interrupt of the same priority)
   shows as MR0I pending with TC already past the reset: that period is counted here. */
#include "clock.h"
#include "lpc17xx.h"

static uint32_t ticks_per_period, tick_hz, period_ns;
static volatile uint32_t periods;
static void (*period_action)(void);

void clock_init(uint32_t pclk_hz, uint32_t period_ms, uint32_t priority, void (*on_period)(void))
{
    tick_hz = pclk_hz;
    ticks_per_period = pclk_hz / 1000u * period_ms;
    period_ns = period_ms * 1000000u;
    period_action = on_period;
    T0TCR = 2;                                           /* reset */
    T0PR = 0;
    T0MR0 = ticks_per_period - 1u;
    T0MCR = T_MCR_MR0I | T_MCR_MR0R;
    NVIC_IPR(TIMER0_IRQn) = (uint8_t)(priority << 3);
    NVIC_ISER0 = 1u << TIMER0_IRQn;
    T0TCR = 1;
}

uint64_t clock_ns(void)
{
    uint32_t tc = T0TC, n = periods;
    if ((T0IR & 1u) && tc < ticks_per_period / 2u)
        n++;
    return (uint64_t)n * period_ns + (uint64_t)tc * 1000000000u / tick_hz;
}

void TIMER0_IRQHandler(void)
{
    T0IR = 1;
    periods++;
    period_action();
}
