/* board.c - rip_hal.h on a NUCLEO-F446RE (STM32F446RE, Cortex-M4F), registers only.
 *
 * Pins (see firmware/README.md): TIM3 encoder mode on PA6/PA7 = arm encoder A/B; TIM4 on
 * PB6/PB7 = pendulum encoder A/B; DAC1 on PA4 = current command (0..3.3 V for -i_max..+i_max,
 * 1.65 V = 0 A); PB5 = amplifier enable (high = enabled); DAC2 on PA5 = extension command
 * (0..3.3 V for 0..stroke; PA5 also drives LED LD2); ADC1 IN0 on PA0 = current sense
 * (same scale as the command); ADC1 IN1 on PA1 = extension feedback; USART2 PA2/PA3 (the
 * ST-LINK virtual COM port) at 1 Mbaud 8N1; PC13 (blue button, active low) = e-stop.
 * The core clock is the 16 MHz HSI (no PLL set-up). NOT RUN ON A PHYSICAL BOARD.
 */
#include "rip_hal.h"
#include "stm32f446.h"

#define HSI_HZ 16000000u
#define BAUD 1000000u
#define VREF 3.3
#define DAC_FULL 4095.0
#define TXBUF 256u

/* Scales of the analog interfaces: the core's configured limits (set by main.c). */
double rip_board_current_limit = 10.0; /* [A] at full scale */
double rip_board_stroke = 0.6;         /* [m] at full scale */

static uint32_t last_tim2;
static uint64_t micros_hi;
static uint64_t next_sample_us;
static uint16_t enc_last[2];
static int32_t enc_pos[2];
static uint8_t txbuf[TXBUF];
static uint32_t tx_head, tx_count;

static void gpio_mode(uint32_t base, uint32_t pin, uint32_t mode, uint32_t af)
{
    GPIO_MODER(base) = (GPIO_MODER(base) & ~(3u << (2u * pin))) | (mode << (2u * pin));
    if (mode == 2u) {
        if (pin < 8u)
            GPIO_AFRL(base) = (GPIO_AFRL(base) & ~(15u << (4u * pin))) | (af << (4u * pin));
        else
            GPIO_AFRH(base) = (GPIO_AFRH(base) & ~(15u << (4u * (pin - 8u)))) | (af << (4u * (pin - 8u)));
    }
}

static void encoder_init(uint32_t tim)
{
    TIM_ARR(tim) = 0xFFFFu;
    TIM_CCMR1(tim) = (1u << 0) | (1u << 8); /* CC1S = TI1, CC2S = TI2 */
    TIM_CCER(tim) = 0u;
    TIM_SMCR(tim) = 3u; /* encoder mode 3: count on both edges of both inputs */
    TIM_CR1(tim) = 1u;
}

void rip_hal_init(void)
{
    SCB_CPACR |= 0xFu << 20; /* FPU (CP10, CP11) full access */
    RCC_AHB1ENR |= 7u;       /* GPIOA, GPIOB, GPIOC */
    RCC_APB1ENR |= (1u << 0) | (1u << 1) | (1u << 2) | (1u << 17) | (1u << 29); /* TIM2-4, USART2, DAC */
    RCC_APB2ENR |= 1u << 8;  /* ADC1 */
    /* TIM2: free-running 32-bit microsecond counter */
    TIM_PSC(TIM2_BASE) = HSI_HZ / 1000000u - 1u;
    TIM_ARR(TIM2_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM2_BASE) = 1u;
    TIM_CR1(TIM2_BASE) = 1u;
    /* encoders */
    gpio_mode(GPIOA_BASE, 6u, 2u, 2u);
    gpio_mode(GPIOA_BASE, 7u, 2u, 2u);
    gpio_mode(GPIOB_BASE, 6u, 2u, 2u);
    gpio_mode(GPIOB_BASE, 7u, 2u, 2u);
    encoder_init(TIM3_BASE);
    encoder_init(TIM4_BASE);
    /* DAC outputs, amplifier enable low */
    gpio_mode(GPIOA_BASE, 4u, 3u, 0u);
    gpio_mode(GPIOA_BASE, 5u, 3u, 0u);
    GPIO_BSRR(GPIOB_BASE) = 1u << (5u + 16u);
    gpio_mode(GPIOB_BASE, 5u, 1u, 0u);
    DAC_CR = (1u << 0) | (1u << 16);
    DAC_DHR12R1 = 2048u;
    DAC_DHR12R2 = 0u;
    /* ADC inputs */
    gpio_mode(GPIOA_BASE, 0u, 3u, 0u);
    gpio_mode(GPIOA_BASE, 1u, 3u, 0u);
    ADC1_SMPR2 = (3u << 0) | (3u << 3); /* 56 cycles on IN0, IN1 */
    ADC1_CR2 = 1u;
    /* USART2 */
    gpio_mode(GPIOA_BASE, 2u, 2u, 7u);
    gpio_mode(GPIOA_BASE, 3u, 2u, 7u);
    USART_BRR(USART2_BASE) = HSI_HZ / BAUD;
    USART_CR1(USART2_BASE) = (1u << 13) | (1u << 3) | (1u << 2);
    /* e-stop button, pull-up */
    gpio_mode(GPIOC_BASE, 13u, 0u, 0u);
    GPIO_PUPDR(GPIOC_BASE) = (GPIO_PUPDR(GPIOC_BASE) & ~(3u << 26)) | (1u << 26);
    next_sample_us = 0u;
}

uint64_t rip_hal_micros(void)
{
    uint32_t now = TIM_CNT(TIM2_BASE);
    if (now < last_tim2)
        micros_hi += 1ull << 32;
    last_tim2 = now;
    return micros_hi | now;
}

int rip_hal_sample_due(uint64_t period_us, int *late)
{
    uint64_t now = rip_hal_micros();
    if (next_sample_us == 0u)
        next_sample_us = now;
    if (now < next_sample_us)
        return 0;
    *late = now - next_sample_us > period_us / 2u;
    next_sample_us += period_us;
    if (now > next_sample_us + 5u * period_us)
        next_sample_us = now + period_us; /* starved far beyond a sample: restart the schedule */
    return 1;
}

static int32_t encoder(uint32_t tim, int i)
{
    uint16_t now = (uint16_t)TIM_CNT(tim);
    enc_pos[i] += (int16_t)(uint16_t)(now - enc_last[i]); /* 16-bit counter, extended */
    enc_last[i] = now;
    return enc_pos[i];
}

void rip_hal_read_encoders(int32_t *arm_counts, int32_t *pendulum_counts)
{
    *arm_counts = encoder(TIM3_BASE, 0);
    *pendulum_counts = encoder(TIM4_BASE, 1);
}

static double adc(uint32_t channel)
{
    ADC1_SQR3 = channel;
    ADC1_CR2 |= 1u << 30;
    while (!(ADC1_SR & (1u << 1))) {
    }
    return (double)(ADC1_DR & 0xFFFu) / DAC_FULL;
}

double rip_hal_read_current(void) { return (adc(0u) * 2.0 - 1.0) * rip_board_current_limit; }

double rip_hal_read_extension(void) { return adc(1u) * rip_board_stroke; }

static uint32_t dac_code(double fraction)
{
    double v = fraction < 0.0 ? 0.0 : (fraction > 1.0 ? 1.0 : fraction);
    return (uint32_t)(v * DAC_FULL + 0.5);
}

void rip_hal_set_current(double amps, int enabled)
{
    if (!enabled)
        amps = 0.0;
    DAC_DHR12R1 = dac_code(0.5 + 0.5 * amps / rip_board_current_limit);
    GPIO_BSRR(GPIOB_BASE) = enabled ? (1u << 5) : (1u << (5u + 16u));
}

void rip_hal_set_extension(double metres) { DAC_DHR12R2 = dac_code(metres / rip_board_stroke); }

size_t rip_hal_uart_read(uint8_t *buf, size_t cap)
{
    size_t n = 0;
    while (n < cap && (USART_SR(USART2_BASE) & (1u << 5)))
        buf[n++] = (uint8_t)USART_DR(USART2_BASE);
    return n;
}

void rip_hal_uart_write(const uint8_t *data, size_t n)
{
    size_t i;
    for (i = 0; i < n && tx_count < TXBUF; ++i) {
        txbuf[(tx_head + tx_count) % TXBUF] = data[i];
        tx_count++;
    }
}

void rip_hal_poll(void)
{
    while (tx_count && (USART_SR(USART2_BASE) & (1u << 7))) {
        USART_DR(USART2_BASE) = txbuf[tx_head];
        tx_head = (tx_head + 1u) % TXBUF;
        tx_count--;
    }
}

uint32_t rip_hal_boot_id(void *ctx)
{
    /* FNV-1a of the chip's unique id and the time at boot: differs per chip and per reset */
    uint32_t h = 2166136261u, i;
    uint64_t t = rip_hal_micros();
    (void)ctx;
    for (i = 0; i < 3u; ++i) {
        h = (h ^ REG(UID_BASE + 4u * i)) * 16777619u;
    }
    h = (h ^ (uint32_t)t) * 16777619u;
    return h ? h : 1u;
}

int rip_hal_estop_pressed(void) { return !(GPIO_IDR(GPIOC_BASE) & (1u << 13)); }
