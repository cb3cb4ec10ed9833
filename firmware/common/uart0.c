/* UART0 transmit by polling: each byte waits for the holding register to be empty. */
#include "uart0.h"
#include "lpc17xx.h"

void uart0_init(uint32_t dll, uint32_t fdr)
{
    U0LCR = 0x83;                /* 8N1, DLAB */
    U0DLL = dll & 0xFFu;
    U0DLM = dll >> 8;
    U0FDR = fdr;
    U0LCR = 0x03;
    U0FCR = 0x07;
}

void uart0_puts(const char *s)
{
    for (; *s; s++) {
        while (!(U0LSR & LSR_THRE)) { }
        U0RBR_THR = (uint8_t)*s;
    }
}

void uart0_putu(uint32_t v)
{
    char buf[11];
    int i = 10;
    buf[i] = 0;
    do { buf[--i] = (char)('0' + v % 10); v /= 10; } while (v && i);
    uart0_puts(&buf[i]);
}

void uart0_puthex(uint32_t v)
{
    char buf[9];
    for (int i = 7; i >= 0; i--, v >>= 4)
        buf[i] = "0123456789abcdef"[v & 0xF];
    buf[8] = 0;
    uart0_puts(buf);
}
