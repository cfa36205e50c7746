/* rip_framing.c - CRC-32, COBS and the stream decoder of protocol v1 (docs/protocol.md, Framing).
 * Mirrors rip_env/hardware/framing.py byte for byte (tests/test_firmware_differential.py). */
#include "rip_core.h"

static uint32_t crc_table[256];
static int crc_ready;

static void crc_init(void)
{
    uint32_t i, k, c;
    for (i = 0; i < 256u; ++i) {
        c = i;
        for (k = 0; k < 8u; ++k)
            c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
        crc_table[i] = c;
    }
    crc_ready = 1;
}

uint32_t rip_crc32(const uint8_t *data, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    size_t i;
    if (!crc_ready)
        crc_init();
    for (i = 0; i < n; ++i)
        c = crc_table[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

size_t rip_frame_encode(const uint8_t *payload, size_t n, uint8_t *out)
{
    uint8_t raw[RIP_MAX_PAYLOAD + RIP_CRC_SIZE];
    uint32_t crc;
    size_t i, code_at = 0, o = 1, len;
    uint8_t code = 1;
    if (n > RIP_MAX_PAYLOAD)
        n = RIP_MAX_PAYLOAD;
    for (i = 0; i < n; ++i)
        raw[i] = payload[i];
    crc = rip_crc32(payload, n);
    raw[n] = (uint8_t)crc;
    raw[n + 1] = (uint8_t)(crc >> 8);
    raw[n + 2] = (uint8_t)(crc >> 16);
    raw[n + 3] = (uint8_t)(crc >> 24);
    len = n + RIP_CRC_SIZE;
    /* COBS as the cobs package encodes it (no trailing group added after a full 0xFF run at the end). */
    for (i = 0; i < len; ++i) {
        if (raw[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = raw[i];
            ++code;
            if (code == 0xFFu) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
                if (i + 1 == len) {
                    /* a full group ends the data: the cobs package writes no empty group */
                    --o;
                    out[o++] = 0;
                    return o;
                }
            }
        }
    }
    out[code_at] = code;
    out[o++] = 0;
    return o;
}

/* cobs.decode of in[0..n): the decoded length, or -1 (DecodeError). */
static long cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t idx = 0, o = 0, end, k;
    uint8_t code;
    if (n == 0)
        return 0;
    for (;;) {
        code = in[idx];
        if (code == 0)
            return -1;
        ++idx;
        end = idx + code - 1u;
        for (k = idx; k < end && k < n; ++k) {
            if (in[k] == 0)
                return -1;
            if (o >= cap)
                return -1;
            out[o++] = in[k];
        }
        idx = end;
        if (idx > n)
            return -1;
        if (idx < n) {
            if (code < 0xFFu) {
                if (o >= cap)
                    return -1;
                out[o++] = 0;
            }
        } else {
            break;
        }
    }
    return (long)o;
}

void rip_decoder_init(rip_decoder_t *d)
{
    d->len = 0;
    d->discarding = 0;
    d->counters.frames = d->counters.cobs_errors = d->counters.crc_errors = d->counters.oversize = 0;
}

void rip_decoder_reset(rip_decoder_t *d)
{
    d->len = 0;
    d->discarding = 0;
}

static void chunk_done(rip_decoder_t *d, rip_payload_fn on_payload, void *ctx)
{
    uint8_t raw[RIP_MAX_ENCODED];
    long m;
    size_t pn;
    uint32_t crc;
    if (d->len == 0)
        return; /* back-to-back delimiters are idle fill */
    m = cobs_decode(d->buf, d->len, raw, sizeof raw);
    d->len = 0;
    if (m < 0 || (size_t)m <= RIP_CRC_SIZE) {
        d->counters.cobs_errors++;
        return;
    }
    pn = (size_t)m - RIP_CRC_SIZE;
    crc = (uint32_t)raw[pn] | ((uint32_t)raw[pn + 1] << 8) | ((uint32_t)raw[pn + 2] << 16)
          | ((uint32_t)raw[pn + 3] << 24);
    if (crc != rip_crc32(raw, pn)) {
        d->counters.crc_errors++;
        return;
    }
    d->counters.frames++;
    on_payload(ctx, raw, pn);
}

void rip_decoder_feed(rip_decoder_t *d, const uint8_t *data, size_t n, rip_payload_fn on_payload, void *ctx)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        uint8_t b = data[i];
        if (b == 0) {
            if (d->discarding) {
                /* the rest of an oversize run ends here: resynchronised */
                d->discarding = 0;
                d->len = 0;
            } else {
                chunk_done(d, on_payload, ctx);
            }
        } else if (!d->discarding) {
            if (d->len >= RIP_MAX_ENCODED) {
                d->counters.oversize++;
                d->len = 0;
                d->discarding = 1;
            } else {
                d->buf[d->len++] = b;
            }
        }
    }
}
