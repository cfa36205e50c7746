/* rip_tick.c - one sample of the core through the HAL (boards only; the host build leaves it out). */
#include "rip_hal.h"

void rip_core_tick(rip_core_t *c, int late)
{
    uint8_t payload[RIP_MAX_PAYLOAD];
    uint8_t wire[RIP_MAX_WIRE];
    rip_actuation_t a;
    rip_sensors_t s;
    size_t n;
    while ((n = rip_core_pop_out(c, payload)) != 0)
        rip_hal_uart_write(wire, rip_frame_encode(payload, n, wire));
    rip_core_begin(c, late, &a);
    rip_hal_set_current(a.current, c->enabled);
    rip_hal_set_extension(a.extension);
    rip_hal_read_encoders(&s.arm_counts, &s.pendulum_counts);
    s.current = rip_hal_read_current();
    s.extension = rip_hal_read_extension();
    n = rip_core_end(c, &s, payload);
    rip_hal_uart_write(wire, rip_frame_encode(payload, n, wire));
    rip_core_sent(c, rip_hal_micros());
}
