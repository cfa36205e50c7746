/* startup.c - vector table and reset handler for the STM32F446RE (no vendor SDK). */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);

void Default_Handler(void)
{
    for (;;) {
    }
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata)
        *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;)
        *dst++ = 0u;
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* FPU before any float code */
    (void)main();
    for (;;) {
    }
}

/* Cortex-M4 core exceptions; the peripheral interrupts are unused (the main loop polls). */
#define H(f) ((uintptr_t)(f))
__attribute__((section(".isr_vector"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&_estack, H(Reset_Handler), H(Default_Handler), H(Default_Handler), H(Default_Handler),
    H(Default_Handler), H(Default_Handler), 0, 0, 0, 0, H(Default_Handler), H(Default_Handler), 0,
    H(Default_Handler), H(Default_Handler),
};
