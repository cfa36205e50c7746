/*
 * rip_core.h - the device side of wire protocol v1.1 (docs/protocol.md), portable C99.
 *
 * The core is the firmware's logic with no clock and no I/O of its own, exactly like the
 * Python emulator's Device (rip_env/hardware/emulator.py), one sample at a time:
 *
 *   bytes in  -> rip_decoder_feed()  -> payloads -> rip_core_handle(payload, now_us)
 *   each sample: rip_core_begin(late) -> actuation (current A, extension m) -> the plant moves
 *                for one period -> rip_core_end(sensors) -> TELEMETRY payload -> rip_frame_encode
 *   HELLOs (at boot, on request) are queued: rip_core_pop_out() before each sample.
 *
 * The hardware the core needs (encoders, current amplifier, extension drive, clock, UART) is
 * behind rip_hal.h; rip_core_tick() runs one sample through it. No dynamic allocation: every
 * object is a plain struct the caller places (static storage on the board).
 */
#ifndef RIP_CORE_H
#define RIP_CORE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RIP_VERSION_MAJOR 1u
#define RIP_VERSION_MINOR 1u

/* Frame types (first payload byte). */
#define RIP_HELLO 0x01u
#define RIP_TELEMETRY 0x02u
#define RIP_BUSY 0x03u
#define RIP_HELLO_REQUEST 0x81u
#define RIP_COMMAND 0x82u
#define RIP_EMULATOR 0x90u

/* Payload sizes [bytes], type byte included. */
#define RIP_HELLO_SIZE 77u
#define RIP_TELEMETRY_SIZE 50u
#define RIP_BUSY_SIZE 23u
#define RIP_HELLO_REQUEST_SIZE 7u
#define RIP_COMMAND_SIZE 18u
#define RIP_EMULATOR_SIZE 42u
#define RIP_MAX_PAYLOAD 77u
#define RIP_CRC_SIZE 4u
/* Longest encoded frame without its 0x00 delimiter [bytes] (framing.MAX_ENCODED). */
#define RIP_MAX_ENCODED (RIP_MAX_PAYLOAD + RIP_CRC_SIZE + (RIP_MAX_PAYLOAD + RIP_CRC_SIZE) / 254u + 2u)
/* Longest wire frame: encoded bytes plus the delimiter [bytes]. */
#define RIP_MAX_WIRE (RIP_MAX_ENCODED + 1u)

/* COMMAND modes. */
#define RIP_MODE_DISABLE 0u
#define RIP_MODE_ENABLE 1u
#define RIP_MODE_ESTOP 2u
#define RIP_MODE_CLEAR 3u

/* EMULATOR ops (honoured only with RIP_CAP_TEST_COMMANDS). */
#define RIP_OP_PLACE 1u
#define RIP_OP_REBOOT 2u
#define RIP_OP_ESTOP_BUTTON 3u

/* HELLO capability bits. */
#define RIP_CAP_TEST_COMMANDS 0x0001u

/* TELEMETRY status flags. */
#define RIP_FLAG_ENABLED 0x0001u
#define RIP_FLAG_WATCHDOG 0x0002u
#define RIP_FLAG_ESTOP 0x0004u
#define RIP_FLAG_ARM_LIMIT 0x0008u
#define RIP_FLAG_CURRENT_CLAMPED 0x0010u
#define RIP_FLAG_EXTENSION_CLAMPED 0x0020u
#define RIP_FLAG_COMMAND_LATE 0x0040u
#define RIP_FLAG_RX_ERROR 0x0080u
#define RIP_FLAG_HELD 0x0100u
#define RIP_FLAG_DEADLINE_MISS 0x0200u
#define RIP_FLAG_REFUSED 0x0400u

/* TELEMETRY fault codes (the first latched fault). */
#define RIP_FAULT_NONE 0u
#define RIP_FAULT_WATCHDOG 1u
#define RIP_FAULT_ESTOP 2u
#define RIP_FAULT_ARM_LIMIT 3u

/* PLACE limits (a hand does not spin a pendulum faster) [rad], [rad/s]. */
#define RIP_PLACE_THETA2_MAX (4.0 * 3.14159265358979323846)
#define RIP_PLACE_RATE_MAX 100.0

/* HELLOs the core keeps unsent (one per HELLO_REQUEST or boot); beyond, the oldest is dropped. */
#define RIP_OUTBOX 16u

/* ------------------------------------------------------------------ framing (rip_framing.c) */

/* zlib's CRC-32 (IEEE 802.3, reflected 0xEDB88320, init and final XOR 0xFFFFFFFF). */
uint32_t rip_crc32(const uint8_t *data, size_t n);

/* COBS(payload || CRC32 LE) || 0x00 into out (at least RIP_MAX_WIRE bytes); returns its length.
 * n must be <= RIP_MAX_PAYLOAD. */
size_t rip_frame_encode(const uint8_t *payload, size_t n, uint8_t *out);

/* Counters of a stream decoder (framing.DecoderCounters). */
typedef struct {
    uint32_t frames;      /* frames whose CRC matched */
    uint32_t cobs_errors; /* chunks that are not valid COBS or too short to hold a CRC */
    uint32_t crc_errors;  /* valid COBS whose CRC did not match */
    uint32_t oversize;    /* runs longer than RIP_MAX_ENCODED without a delimiter */
} rip_decoder_counters_t;

/* Stream decoder: splits bytes at 0x00, checks COBS and CRC (framing.StreamDecoder). */
typedef struct {
    uint8_t buf[RIP_MAX_ENCODED];
    size_t len;
    int discarding;
    rip_decoder_counters_t counters;
} rip_decoder_t;

/* Called with each CRC-checked payload (n bytes, n <= RIP_MAX_ENCODED). */
typedef void (*rip_payload_fn)(void *ctx, const uint8_t *payload, size_t n);

void rip_decoder_init(rip_decoder_t *d);
/* Forget any partial frame (after reopening a port). */
void rip_decoder_reset(rip_decoder_t *d);
/* Add n bytes; calls on_payload for each frame they complete, in order. */
void rip_decoder_feed(rip_decoder_t *d, const uint8_t *data, size_t n, rip_payload_fn on_payload, void *ctx);

/* ------------------------------------------------------------------ device logic (rip_core.c) */

/* Returns a random, non-zero boot id (called at init and at each REBOOT). */
typedef uint32_t (*rip_boot_id_fn)(void *ctx);

/* What the firmware is configured with (the HELLO announces it). */
typedef struct {
    double sample_rate;          /* samples (telemetry frames) per second [Hz], 1..20000 */
    double watchdog_timeout;     /* motor off after this long without a valid command [s], (0, 10] */
    double current_limit;        /* current clamp i_max [A], > 0 */
    double arm_travel;           /* |theta1| beyond this latches ARM_LIMIT [rad], > 0 */
    double stroke;               /* extension travel [m], > 0 */
    uint32_t arm_counts_per_rev; /* theta1 encoder counts per revolution, > 0 */
    uint32_t pendulum_counts_per_rev; /* theta2 encoder counts per revolution, > 0 */
    uint16_t capabilities;       /* RIP_CAP_* */
    uint8_t version_major;       /* announced protocol version (RIP_VERSION_*) */
    uint8_t version_minor;
    uint8_t device_id[16];       /* identity, NUL padded */
    rip_boot_id_fn boot_id;      /* source of boot ids */
    void *boot_id_ctx;
} rip_config_t;

/* Sensor readings of one sample. */
typedef struct {
    int32_t arm_counts;      /* theta1 encoder counts, not wrapped */
    int32_t pendulum_counts; /* theta2 encoder counts, 0 upright */
    double current;          /* measured motor current [A] */
    double extension;        /* measured extension d [m] */
} rip_sensors_t;

/* What rip_core_begin asks of the hardware for the coming period. */
typedef struct {
    double current;   /* amplifier current setpoint [A] (0 when disabled), within +-current_limit */
    double extension; /* extension setpoint [m], within [0, stroke] */
    int place;        /* test only: 1 = hold the plant at place_state (no step this period) */
    double place_state[4]; /* [theta1 rad, theta1' rad/s, theta2 rad, theta2' rad/s] */
    double place_extension; /* [m] */
} rip_actuation_t;

/* The command in force. */
typedef struct {
    uint32_t seq, answers;
    float current, extension;
    uint8_t mode;
} rip_command_t;

/* The firmware state: place it anywhere (static on the board); fields are read-only to callers. */
typedef struct {
    rip_config_t cfg;
    double q1;                 /* arm encoder resolution [rad/count] */
    uint64_t period_us;        /* sample period [us] */
    uint64_t watchdog_samples; /* watchdog timeout in samples, >= 1 */
    uint64_t seq;              /* samples since boot */
    uint32_t boot_id;
    uint16_t latched;          /* latched fault flags */
    uint8_t fault;
    int enabled;
    int has_command;
    rip_command_t command;
    uint64_t command_sample;
    int held;
    double held_state[4];
    double held_extension;
    int answered, refused, rx_error, sent_valid;
    uint64_t sent_at_us;
    uint16_t response_us;
    double last_extension;     /* measured extension of the last sample [m] */
    uint32_t rx_errors, non_finite, late_commands, deadline_misses;
    /* between begin and end */
    uint16_t pending_flags;
    double pending_setpoint;
    int pending_place;
    /* HELLO boot ids not sent yet */
    uint32_t outbox[RIP_OUTBOX];
    uint32_t out_head, out_count;
} rip_core_t;

/* 0 and a ready core, or -1 if cfg is out of range (the core is then unusable).
 * initial_extension: the measured extension at power-up [m]. */
int rip_core_init(rip_core_t *c, const rip_config_t *cfg, double initial_extension);
/* Act on one CRC-checked payload received at device time now_us [us]. */
void rip_core_handle(rip_core_t *c, const uint8_t *payload, size_t n, uint64_t now_us);
/* The link layer dropped count corrupt chunks (COBS, CRC, oversize). */
void rip_core_bad_frames(rip_core_t *c, uint32_t count);
/* The host went away: drop its command (motor off at the next sample). */
void rip_core_disconnect(rip_core_t *c);
/* The e-stop button. */
void rip_core_press_estop(rip_core_t *c);
/* Firmware reset: new boot id, seq from 0, motor off, HELLO queued. */
void rip_core_reboot(rip_core_t *c);
/* Next queued payload (a HELLO) into out (RIP_MAX_PAYLOAD bytes): its length, 0 if none. */
size_t rip_core_pop_out(rip_core_t *c, uint8_t *out);
/* First half of a sample: latch the command, apply the safety rules, fill a.
 * late: the sample started late (counted, flagged DEADLINE_MISS). */
void rip_core_begin(rip_core_t *c, int late, rip_actuation_t *a);
/* Second half: the sensors at the end of the period; writes the TELEMETRY payload
 * (RIP_TELEMETRY_SIZE bytes) into out and returns its length. */
size_t rip_core_end(rip_core_t *c, const rip_sensors_t *s, uint8_t *out);
/* The telemetry of the last sample left at device time now_us [us]. */
void rip_core_sent(rip_core_t *c, uint64_t now_us);
/* The HELLO payload (RIP_HELLO_SIZE bytes) of the current boot into out. */
size_t rip_core_hello(const rip_core_t *c, uint8_t *out);
/* The BUSY payload (RIP_BUSY_SIZE bytes) into out. */
size_t rip_core_busy(const rip_core_t *c, uint8_t *out);
/* sizeof(rip_core_t), sizeof(rip_decoder_t): for hosts that allocate the objects (ctypes). */
size_t rip_core_sizeof(void);
size_t rip_decoder_sizeof(void);

#ifdef __cplusplus
}
#endif
#endif
