/*
 * rip_hal.h - the hardware the firmware core needs, and nothing else.
 *
 * A board support package (firmware/bsp/<board>/) implements these functions; the host build
 * has none of them (the emulator's Python plant stands in, through rip_core_begin/_end, see
 * rip_env/hardware/ccore.py). rip_core_tick() below runs one sample through them.
 *
 * Units: currents in amperes [A], extension in metres [m], time in microseconds [us],
 * angles as encoder counts (the core converts with the counts per revolution of rip_config_t).
 * All functions are called from one context (the main loop); none may block for longer than
 * a few microseconds.
 */
#ifndef RIP_HAL_H
#define RIP_HAL_H

#include <stddef.h>
#include <stdint.h>

#include "rip_core.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One-time set-up of clocks, timers, UART, PWM/DAC outputs; the amplifier starts disabled. */
void rip_hal_init(void);

/* Monotonic time since rip_hal_init [us]; wraps after 2^64 us. */
uint64_t rip_hal_micros(void);

/* Non-blocking: 1 once the next sample instant (one period_us after the previous one) has come,
 * else 0. *late is set to 1 if that instant had passed by more than half a period (a deadline
 * miss, reported as DEADLINE_MISS). period_us: the sample period [us]. */
int rip_hal_sample_due(uint64_t period_us, int *late);

/* Moves bytes between the UART and the BSP's buffers (call it often: at 1 Mbaud a byte arrives
 * every 10 us). */
void rip_hal_poll(void);

/* Encoder positions: theta1 (arm) and theta2 (pendulum, 0 upright) [counts], not wrapped. */
void rip_hal_read_encoders(int32_t *arm_counts, int32_t *pendulum_counts);

/* Measured motor current [A] (the amplifier's current-sense output). */
double rip_hal_read_current(void);

/* Measured extension d [m] (the extension drive's position feedback). */
double rip_hal_read_extension(void);

/* Motor current setpoint for the coming period [A], already within +-current_limit;
 * enabled = 0 disables the amplifier (its enable pin low) whatever amps says. */
void rip_hal_set_current(double amps, int enabled);

/* Extension setpoint for the coming period [m], already within [0, stroke]. */
void rip_hal_set_extension(double metres);

/* UART towards the host: up to cap received bytes into buf (non-blocking); returns how many. */
size_t rip_hal_uart_read(uint8_t *buf, size_t cap);

/* UART towards the host: queue n bytes for sending (non-blocking; the BSP keeps a TX buffer
 * of at least 2 * RIP_MAX_WIRE bytes and drops what does not fit). */
void rip_hal_uart_write(const uint8_t *data, size_t n);

/* A random, non-zero 32-bit boot id (hardware RNG, or a hash of the chip UID and a counter). */
uint32_t rip_hal_boot_id(void *ctx);

/* The e-stop button input: 1 while pressed. */
int rip_hal_estop_pressed(void);

/* One sample through the HAL: queued HELLOs, then begin (safety rules, setpoints out), read the
 * sensors, end (TELEMETRY out). The board reads the sensors right after setting the outputs, so
 * its TELEMETRY k reports the state at the start of period k (the emulator's: at its end). */
void rip_core_tick(rip_core_t *c, int late);

#ifdef __cplusplus
}
#endif
#endif
