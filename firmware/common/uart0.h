/* UART0 (UM10360 ch. 14) for log lines: 8N1, transmit only, polling THRE. */
#ifndef UART0_H
#define UART0_H
#include <stdint.h>

/* the baud rate PCLK / (16 * dll * (1 + DIVADDVAL / MULVAL)), fdr = MULVAL << 4 | DIVADDVAL */
void uart0_init(uint32_t dll, uint32_t fdr);
void uart0_puts(const char *s);
void uart0_putu(uint32_t v);
void uart0_puthex(uint32_t v);

#endif
