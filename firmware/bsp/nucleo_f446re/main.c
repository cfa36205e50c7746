/* main.c - the firmware's main loop on the NUCLEO-F446RE: UART bytes into the decoder and the
 * core, one sample per period through the HAL. NOT RUN ON A PHYSICAL BOARD. */
#include <string.h>

#include "rip_hal.h"

extern double rip_board_current_limit, rip_board_stroke;

static rip_core_t core;
static rip_decoder_t decoder;

static void on_payload(void *ctx, const uint8_t *p, size_t n)
{
    (void)ctx;
    rip_core_handle(&core, p, n, rip_hal_micros());
}

int main(void)
{
    rip_config_t cfg;
    uint8_t rx[64];
    memset(&cfg, 0, sizeof cfg);
    cfg.sample_rate = 1000.0;
    cfg.watchdog_timeout = 0.02;
    cfg.current_limit = 10.0;
    cfg.arm_travel = 3.14159265358979323846;
    cfg.stroke = 0.6;
    cfg.arm_counts_per_rev = 4096u;
    cfg.pendulum_counts_per_rev = 4096u;
    cfg.capabilities = 0u;
    cfg.version_major = RIP_VERSION_MAJOR;
    cfg.version_minor = RIP_VERSION_MINOR;
    memcpy(cfg.device_id, "rip-f446re", 10);
    cfg.boot_id = rip_hal_boot_id;
    rip_board_current_limit = cfg.current_limit;
    rip_board_stroke = cfg.stroke;
    rip_hal_init();
    rip_decoder_init(&decoder);
    if (rip_core_init(&core, &cfg, rip_hal_read_extension()) != 0)
        for (;;) {
        }
    for (;;) {
        int late = 0;
        size_t n = rip_hal_uart_read(rx, sizeof rx);
        if (n) {
            rip_decoder_counters_t before = decoder.counters;
            rip_decoder_feed(&decoder, rx, n, on_payload, 0);
            rip_core_bad_frames(&core, (decoder.counters.cobs_errors - before.cobs_errors)
                                           + (decoder.counters.crc_errors - before.crc_errors)
                                           + (decoder.counters.oversize - before.oversize));
        }
        rip_hal_poll();
        if (rip_hal_sample_due(core.period_us, &late)) {
            if (rip_hal_estop_pressed())
                rip_core_press_estop(&core);
            rip_core_tick(&core, late);
        }
    }
}
