/* rip_bench.c - host only: times the core's per-sample handling in C (benchmarks/perf_firmware.py).
 * One sample = decode one wire COMMAND answering the previous TELEMETRY and act on it, run the
 * safety rules (begin, end with fixed sensors) and encode the TELEMETRY frame. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "rip_core.h"

static uint64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}

static void on_payload(void *ctx, const uint8_t *p, size_t n)
{
    rip_core_handle((rip_core_t *)ctx, p, n, 0u);
}

/* Runs count samples on a fresh core; writes each one's time [ns] to ns_out; 0, or -1 if cfg
 * is refused. */
int rip_bench_samples(const rip_config_t *cfg, uint64_t *ns_out, size_t count)
{
    static rip_core_t core;
    static rip_decoder_t dec;
    uint8_t cmd[RIP_COMMAND_SIZE] = {RIP_COMMAND, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, RIP_MODE_ENABLE};
    uint8_t wire[RIP_MAX_WIRE], tx[RIP_MAX_WIRE], payload[RIP_MAX_PAYLOAD];
    const float current = 0.5f, extension = 0.1f;
    rip_actuation_t a;
    rip_sensors_t s = {12, -3, 0.5, 0.1};
    size_t i, n, total = 0;
    if (rip_core_init(&core, cfg, 0.0) != 0)
        return -1;
    rip_decoder_init(&dec);
    while (rip_core_pop_out(&core, payload) != 0) {
    }
    for (i = 0; i < 4; ++i) {
        cmd[9 + i] = ((const uint8_t *)&current)[i];
        cmd[13 + i] = ((const uint8_t *)&extension)[i];
    }
    for (i = 0; i < count; ++i) {
        uint64_t t0, t1;
        size_t wn;
        put_u32(cmd + 1, (uint32_t)(i + 1u));
        put_u32(cmd + 5, (uint32_t)(core.seq - 1u));
        wn = rip_frame_encode(cmd, sizeof cmd, wire);
        t0 = now_ns();
        rip_decoder_feed(&dec, wire, wn, on_payload, &core);
        rip_core_begin(&core, 0, &a);
        n = rip_core_end(&core, &s, payload);
        total += rip_frame_encode(payload, n, tx);
        t1 = now_ns();
        ns_out[i] = t1 - t0;
    }
    return total > 0 ? 0 : -1;
}
