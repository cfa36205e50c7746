/* rip_core.c - the device logic of protocol v1.1 (docs/protocol.md, "Device safety rules").
 * Mirrors rip_env/hardware/emulator.py Device sample for sample; the differential test
 * (tests/test_firmware_differential.py) holds the two to identical replies. */
#include "rip_core.h"

#include <math.h>
#include <string.h>

#define RIP_PI 3.14159265358979323846
#define FAULT_FLAGS (RIP_FLAG_WATCHDOG | RIP_FLAG_ESTOP | RIP_FLAG_ARM_LIMIT)

static const uint8_t MAGIC[4] = {'R', 'I', 'P', 'X'};

/* ------------------------------------------------------------------ little-endian fields */
static void put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static void put_u64(uint8_t *p, uint64_t v) { put_u32(p, (uint32_t)v); put_u32(p + 4, (uint32_t)(v >> 32)); }
static void put_f32(uint8_t *p, float f) { uint32_t u; memcpy(&u, &f, 4); put_u32(p, u); }
static void put_f64(uint8_t *p, double f) { uint64_t u; memcpy(&u, &f, 8); put_u64(p, u); }
static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t get_u64(const uint8_t *p) { return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32); }
static float get_f32(const uint8_t *p) { uint32_t u = get_u32(p); float f; memcpy(&f, &u, 4); return f; }
static double get_f64(const uint8_t *p) { uint64_t u = get_u64(p); double f; memcpy(&f, &u, 8); return f; }
/* finite without isfinite() on the bits (works under -ffast-math too) */
static int finite32(const uint8_t *p) { return ((get_u32(p) >> 23) & 0xFFu) != 0xFFu; }
static int finite64(const uint8_t *p) { return ((get_u64(p) >> 52) & 0x7FFu) != 0x7FFu; }

/* Python's round(): to nearest, ties to even. */
static double round_half_even(double x)
{
    double r = floor(x + 0.5);
    if (r - x == 0.5 && fmod(r, 2.0) != 0.0)
        r -= 1.0;
    return r;
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* ------------------------------------------------------------------ state */
static void queue_hello(rip_core_t *c)
{
    uint32_t slot;
    if (c->out_count == RIP_OUTBOX) { /* drop the oldest */
        c->out_head = (c->out_head + 1u) % RIP_OUTBOX;
        c->out_count--;
    }
    slot = (c->out_head + c->out_count) % RIP_OUTBOX;
    c->outbox[slot] = c->boot_id;
    c->out_count++;
}

static void boot(rip_core_t *c)
{
    uint32_t id = c->cfg.boot_id ? c->cfg.boot_id(c->cfg.boot_id_ctx) : 1u;
    c->boot_id = id ? id : 1u;
    c->seq = 0;
    c->latched = 0;
    c->fault = RIP_FAULT_NONE;
    c->enabled = 0;
    c->has_command = 0;
    c->command_sample = 0;
    c->held = 0;
    c->answered = c->refused = c->rx_error = c->sent_valid = 0;
    c->sent_at_us = 0;
    c->response_us = 0xFFFFu;
    queue_hello(c);
}

int rip_core_init(rip_core_t *c, const rip_config_t *cfg, double initial_extension)
{
    double period;
    memset(c, 0, sizeof *c);
    if (!(cfg->sample_rate >= 1.0 && cfg->sample_rate <= 20000.0)
        || !(cfg->watchdog_timeout > 0.0 && cfg->watchdog_timeout <= 10.0)
        || !(cfg->current_limit > 0.0) || !(cfg->arm_travel > 0.0) || !(cfg->stroke > 0.0)
        || cfg->arm_counts_per_rev == 0 || cfg->pendulum_counts_per_rev == 0
        || !(initial_extension == initial_extension))
        return -1;
    c->cfg = *cfg;
    period = 1.0 / cfg->sample_rate;
    c->q1 = 2.0 * RIP_PI / (double)cfg->arm_counts_per_rev;
    c->period_us = (uint64_t)round_half_even(period * 1e6);
    {
        double w = ceil(cfg->watchdog_timeout / period - 1e-9);
        c->watchdog_samples = w < 1.0 ? 1u : (uint64_t)w;
    }
    c->last_extension = initial_extension;
    boot(c);
    return 0;
}

static void latch(rip_core_t *c, uint16_t flag, uint8_t fault)
{
    c->latched |= flag;
    if (c->fault == RIP_FAULT_NONE)
        c->fault = fault;
    c->enabled = 0;
}

static void bad_frame(rip_core_t *c)
{
    c->rx_errors++;
    c->rx_error = 1;
}

void rip_core_bad_frames(rip_core_t *c, uint32_t count)
{
    if (count) {
        c->rx_errors += count;
        c->rx_error = 1;
    }
}

void rip_core_disconnect(rip_core_t *c)
{
    c->has_command = 0;
    c->enabled = 0;
}

void rip_core_press_estop(rip_core_t *c) { latch(c, RIP_FLAG_ESTOP, RIP_FAULT_ESTOP); }

void rip_core_reboot(rip_core_t *c) { boot(c); }

/* ------------------------------------------------------------------ receive */
static void on_command(rip_core_t *c, const uint8_t *p, uint64_t now_us)
{
    rip_command_t k;
    k.seq = get_u32(p + 1);
    k.answers = get_u32(p + 5);
    k.current = get_f32(p + 9);
    k.extension = get_f32(p + 13);
    k.mode = p[17];
    if (c->has_command) {
        uint32_t d = k.seq - c->command.seq;
        if (d == 0 || d >= 0x80000000u)
            return; /* duplicated or reordered on the way: the newer command already holds */
    }
    c->command = k;
    c->has_command = 1;
    c->command_sample = c->seq;
    if (k.answers == (uint32_t)(c->seq - 1u) && !c->answered) {
        c->answered = 1;
        if (c->sent_valid) {
            uint64_t dt = now_us >= c->sent_at_us ? now_us - c->sent_at_us : 0u;
            c->response_us = dt > 0xFFFFu ? 0xFFFFu : (uint16_t)dt;
        }
    }
    if (k.mode == RIP_MODE_ESTOP) {
        latch(c, RIP_FLAG_ESTOP, RIP_FAULT_ESTOP);
    } else if (k.mode == RIP_MODE_CLEAR) {
        c->latched = 0;
        c->fault = RIP_FAULT_NONE;
    }
}

static void on_emulator(rip_core_t *c, const uint8_t *p)
{
    uint8_t op = p[1];
    if (!(c->cfg.capabilities & RIP_CAP_TEST_COMMANDS)) {
        bad_frame(c);
        return;
    }
    if (op == RIP_OP_PLACE) {
        double s[4], ext;
        int i;
        for (i = 0; i < 4; ++i)
            s[i] = get_f64(p + 2 + 8 * i);
        ext = get_f64(p + 34);
        if (!(fabs(s[0]) <= c->cfg.arm_travel && fabs(s[2]) <= RIP_PLACE_THETA2_MAX
              && fabs(s[1]) <= RIP_PLACE_RATE_MAX && fabs(s[3]) <= RIP_PLACE_RATE_MAX)) {
            bad_frame(c); /* outside what a hand can place */
            return;
        }
        for (i = 0; i < 4; ++i)
            c->held_state[i] = s[i];
        c->held_extension = clamp(ext, 0.0, c->cfg.stroke);
        c->held = 1;
    } else if (op == RIP_OP_REBOOT) {
        boot(c);
    } else {
        rip_core_press_estop(c);
    }
}

void rip_core_handle(rip_core_t *c, const uint8_t *p, size_t n, uint64_t now_us)
{
    uint8_t kind;
    int i;
    if (n == 0) {
        bad_frame(c);
        return;
    }
    kind = p[0];
    switch (kind) {
    case RIP_COMMAND:
        if (n != RIP_COMMAND_SIZE)
            break;
        if (!finite32(p + 9) || !finite32(p + 13)) {
            c->non_finite++; /* never a value: dropped whole, as a corrupt frame is */
            break;
        }
        if (p[17] > RIP_MODE_CLEAR)
            break;
        on_command(c, p, now_us);
        return;
    case RIP_HELLO_REQUEST:
        if (n != RIP_HELLO_REQUEST_SIZE || memcmp(p + 1, MAGIC, 4) != 0)
            break;
        /* a handshake opens a new host session: the previous session's command no longer holds */
        rip_core_disconnect(c);
        queue_hello(c);
        return;
    case RIP_EMULATOR:
        if (n != RIP_EMULATOR_SIZE)
            break;
        for (i = 0; i < 5; ++i)
            if (!finite64(p + 2 + 8 * i)) {
                c->non_finite++;
                bad_frame(c);
                return;
            }
        if (p[1] < RIP_OP_PLACE || p[1] > RIP_OP_ESTOP_BUTTON)
            break;
        on_emulator(c, p);
        return;
    case RIP_TELEMETRY: /* device-to-host frames arriving here: rx errors (non-finite counted) */
        if (n == RIP_TELEMETRY_SIZE && (!finite32(p + 23) || !finite32(p + 27) || !finite32(p + 31)))
            c->non_finite++;
        break;
    case RIP_HELLO:
        if (n == RIP_HELLO_SIZE)
            for (i = 0; i < 5; ++i)
                if (!finite64(p + 37 + 8 * i)) {
                    c->non_finite++;
                    break;
                }
        break;
    default:
        break;
    }
    bad_frame(c);
}

/* ------------------------------------------------------------------ one sample */
void rip_core_begin(rip_core_t *c, int late, rip_actuation_t *a)
{
    uint16_t flags = 0;
    int want;
    double setpoint = 0.0, ext_sp = c->last_extension;
    double i_max = c->cfg.current_limit, stroke = c->cfg.stroke;
    if (late) {
        c->deadline_misses++;
        flags |= RIP_FLAG_DEADLINE_MISS;
    }
    want = c->has_command && c->command.mode == RIP_MODE_ENABLE;
    if (want && c->latched) {
        c->refused = 1;
        want = 0;
    }
    if (want && c->seq - c->command_sample + 1u >= c->watchdog_samples) {
        /* the command arrived before sample command_sample; by now it is at most
         * watchdog_samples periods old */
        latch(c, RIP_FLAG_WATCHDOG, RIP_FAULT_WATCHDOG);
        want = 0;
    }
    if (c->enabled && want && c->seq > 0 && !c->answered) {
        flags |= RIP_FLAG_COMMAND_LATE;
        c->late_commands++;
    }
    c->enabled = want;
    if (c->has_command) {
        if (c->enabled) {
            setpoint = (double)c->command.current;
            if (!(-i_max <= setpoint && setpoint <= i_max)) {
                setpoint = clamp(setpoint, -i_max, i_max);
                flags |= RIP_FLAG_CURRENT_CLAMPED;
            }
        }
        ext_sp = (double)c->command.extension;
        if (!(0.0 <= ext_sp && ext_sp <= stroke)) {
            ext_sp = clamp(ext_sp, 0.0, stroke);
            flags |= RIP_FLAG_EXTENSION_CLAMPED;
        }
    }
    a->place = 0;
    if (c->held) {
        int i;
        a->place = 1;
        for (i = 0; i < 4; ++i)
            a->place_state[i] = c->held_state[i];
        a->place_extension = c->held_extension;
        if (c->enabled) {
            /* the hand lets go where the motor takes over: this sample is the placed state */
            c->held = 0;
            setpoint = 0.0;
        } else {
            flags |= RIP_FLAG_HELD;
        }
    }
    a->current = setpoint;
    a->extension = ext_sp;
    c->pending_flags = flags;
    c->pending_setpoint = setpoint;
    c->pending_place = a->place;
}

size_t rip_core_end(rip_core_t *c, const rip_sensors_t *s, uint8_t *out)
{
    uint16_t flags = c->pending_flags;
    uint32_t ack = c->has_command ? c->command.seq : 0u;
    if (!c->pending_place) {
        double counts = fabs((double)s->arm_counts);
        if (counts * c->q1 > c->cfg.arm_travel)
            latch(c, RIP_FLAG_ARM_LIMIT, RIP_FAULT_ARM_LIMIT);
    }
    c->last_extension = s->extension;
    if (c->enabled)
        flags |= RIP_FLAG_ENABLED;
    if (c->refused) {
        flags |= RIP_FLAG_REFUSED;
        c->refused = 0;
    }
    if (c->rx_error) {
        flags |= RIP_FLAG_RX_ERROR;
        c->rx_error = 0;
    }
    flags |= c->latched;
    out[0] = RIP_TELEMETRY;
    put_u32(out + 1, (uint32_t)c->seq);
    put_u16(out + 5, (uint16_t)c->boot_id);
    put_u64(out + 7, c->seq * c->period_us);
    put_u32(out + 15, (uint32_t)s->arm_counts);
    put_u32(out + 19, (uint32_t)s->pendulum_counts);
    put_f32(out + 23, (float)s->current);
    put_f32(out + 27, (float)s->extension);
    put_f32(out + 31, (float)c->pending_setpoint);
    put_u32(out + 35, ack);
    put_u16(out + 39, flags);
    out[41] = c->fault;
    put_u16(out + 42, c->response_us);
    put_u16(out + 44, (uint16_t)c->rx_errors);
    put_u16(out + 46, (uint16_t)c->late_commands);
    put_u16(out + 48, (uint16_t)c->deadline_misses);
    c->seq++;
    c->answered = 0;
    c->response_us = 0xFFFFu;
    return RIP_TELEMETRY_SIZE;
}

void rip_core_sent(rip_core_t *c, uint64_t now_us)
{
    c->sent_at_us = now_us;
    c->sent_valid = 1;
}

static size_t hello_for(const rip_core_t *c, uint32_t boot_id, uint8_t *out)
{
    out[0] = RIP_HELLO;
    memcpy(out + 1, MAGIC, 4);
    out[5] = c->cfg.version_major;
    out[6] = c->cfg.version_minor;
    put_u16(out + 7, c->cfg.capabilities);
    put_u32(out + 9, boot_id);
    memcpy(out + 13, c->cfg.device_id, 16);
    put_u32(out + 29, c->cfg.arm_counts_per_rev);
    put_u32(out + 33, c->cfg.pendulum_counts_per_rev);
    put_f64(out + 37, c->cfg.current_limit);
    put_f64(out + 45, c->cfg.arm_travel);
    put_f64(out + 53, c->cfg.stroke);
    put_f64(out + 61, c->cfg.sample_rate);
    put_f64(out + 69, c->cfg.watchdog_timeout);
    return RIP_HELLO_SIZE;
}

size_t rip_core_hello(const rip_core_t *c, uint8_t *out) { return hello_for(c, c->boot_id, out); }

size_t rip_core_pop_out(rip_core_t *c, uint8_t *out)
{
    uint32_t id;
    if (c->out_count == 0)
        return 0;
    id = c->outbox[c->out_head];
    c->out_head = (c->out_head + 1u) % RIP_OUTBOX;
    c->out_count--;
    return hello_for(c, id, out);
}

size_t rip_core_busy(const rip_core_t *c, uint8_t *out)
{
    out[0] = RIP_BUSY;
    memcpy(out + 1, MAGIC, 4);
    out[5] = c->cfg.version_major;
    out[6] = c->cfg.version_minor;
    memcpy(out + 7, c->cfg.device_id, 16);
    return RIP_BUSY_SIZE;
}

size_t rip_core_sizeof(void) { return sizeof(rip_core_t); }
size_t rip_decoder_sizeof(void) { return sizeof(rip_decoder_t); }
