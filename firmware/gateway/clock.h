/* The gateway's time: TIMER0 free-running from PCLK with a match every period (the
   heartbeat), its interrupt counting periods; the instant in ns is periods and TC. */
#ifndef CLOCK_H
#define CLOCK_H
#include <stdint.h>

/* starts TIMER0 at once (the clock's zero); `on_period` runs in its interrupt, at `priority` */
void clock_init(uint32_t pclk_hz, uint32_t period_ms, uint32_t priority, void (*on_period)(void));
/* ns since clock_init; called where the clock's interrupt cannot run (an interrupt of its
   priority, or with interrupts masked) */
uint64_t clock_ns(void);

#endif
