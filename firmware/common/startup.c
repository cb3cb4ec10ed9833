/* Start-up code for the LPC1768 (ARMv7-M ARM B1.5.3: the vector table's first word is the
   initial main stack pointer, the second the reset handler). The reset handler copies
   initialised data from flash, clears .bss and calls main(). Every handler the firmware
   does not define is Default_Handler, an idle loop. */
#include <stdint.h>

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
extern int main(void);

void Reset_Handler(void);
void Default_Handler(void) { for (;;) { } }

#define WEAK_ALIAS __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) WEAK_ALIAS;
void HardFault_Handler(void) WEAK_ALIAS;
void SVC_Handler(void) WEAK_ALIAS;
void PendSV_Handler(void) WEAK_ALIAS;
void SysTick_Handler(void) WEAK_ALIAS;
void TIMER0_IRQHandler(void) WEAK_ALIAS;
void TIMER1_IRQHandler(void) WEAK_ALIAS;
void TIMER2_IRQHandler(void) WEAK_ALIAS;
void TIMER3_IRQHandler(void) WEAK_ALIAS;
void CAN_IRQHandler(void) WEAK_ALIAS;
void ENET_IRQHandler(void) WEAK_ALIAS;

__attribute__((section(".vectors"), used))
void (*const vector_table[16 + 35])(void) = {
    (void (*)(void))&_estack, Reset_Handler, NMI_Handler, HardFault_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0,
    SVC_Handler, Default_Handler, 0, PendSV_Handler, SysTick_Handler,
    [16 + 1] = TIMER0_IRQHandler, [16 + 2] = TIMER1_IRQHandler,
    [16 + 3] = TIMER2_IRQHandler, [16 + 4] = TIMER3_IRQHandler,
    [16 + 25] = CAN_IRQHandler, [16 + 28] = ENET_IRQHandler,
};

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata)
        *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss; dst++)
        *dst = 0;
    main();
    for (;;) { }
}
