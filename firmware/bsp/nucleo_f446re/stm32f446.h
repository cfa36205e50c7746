/* stm32f446.h - the few STM32F446 registers the board support uses (RM0390), no vendor SDK. */
#ifndef STM32F446_H
#define STM32F446_H
#include <stdint.h>

#define REG(addr) (*(volatile uint32_t *)(addr))

#define RCC_BASE 0x40023800u
#define RCC_AHB1ENR REG(RCC_BASE + 0x30u)
#define RCC_APB1ENR REG(RCC_BASE + 0x40u)
#define RCC_APB2ENR REG(RCC_BASE + 0x44u)

#define GPIOA_BASE 0x40020000u
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIO_MODER(b) REG((b) + 0x00u)
#define GPIO_PUPDR(b) REG((b) + 0x0Cu)
#define GPIO_IDR(b) REG((b) + 0x10u)
#define GPIO_BSRR(b) REG((b) + 0x18u)
#define GPIO_AFRL(b) REG((b) + 0x20u)
#define GPIO_AFRH(b) REG((b) + 0x24u)

#define TIM2_BASE 0x40000000u
#define TIM3_BASE 0x40000400u
#define TIM4_BASE 0x40000800u
#define TIM_CR1(b) REG((b) + 0x00u)
#define TIM_SMCR(b) REG((b) + 0x08u)
#define TIM_EGR(b) REG((b) + 0x14u)
#define TIM_CCMR1(b) REG((b) + 0x18u)
#define TIM_CCER(b) REG((b) + 0x20u)
#define TIM_CNT(b) REG((b) + 0x24u)
#define TIM_PSC(b) REG((b) + 0x28u)
#define TIM_ARR(b) REG((b) + 0x2Cu)

#define USART2_BASE 0x40004400u
#define USART_SR(b) REG((b) + 0x00u)
#define USART_DR(b) REG((b) + 0x04u)
#define USART_BRR(b) REG((b) + 0x08u)
#define USART_CR1(b) REG((b) + 0x0Cu)

#define DAC_BASE 0x40007400u
#define DAC_CR REG(DAC_BASE + 0x00u)
#define DAC_DHR12R1 REG(DAC_BASE + 0x08u)
#define DAC_DHR12R2 REG(DAC_BASE + 0x14u)

#define ADC1_BASE 0x40012000u
#define ADC1_SR REG(ADC1_BASE + 0x00u)
#define ADC1_CR2 REG(ADC1_BASE + 0x08u)
#define ADC1_SMPR2 REG(ADC1_BASE + 0x10u)
#define ADC1_SQR3 REG(ADC1_BASE + 0x34u)
#define ADC1_DR REG(ADC1_BASE + 0x4Cu)

#define SCB_CPACR REG(0xE000ED88u)
#define UID_BASE 0x1FFF7A10u

#endif
