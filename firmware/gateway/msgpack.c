/* MessagePack writer and reader for the link's messages (the format's specification:
   github.com/msgpack/msgpack/blob/master/spec.md). Big-endian multi-byte values. */
#include "msgpack.h"
#include <string.h>

void mp_writer_init(struct mp_writer *w, uint8_t *buf, uint32_t size)
{
    w->p = buf;
    w->end = buf + size;
    w->overflow = 0;
}

static void put(struct mp_writer *w, uint8_t type, uint64_t v, int bytes)
{
    if (w->end - w->p < 1 + bytes) {
        w->overflow = 1;
        return;
    }
    *w->p++ = type;
    for (int i = bytes - 1; i >= 0; i--)
        *w->p++ = (uint8_t)(v >> (8 * i));
}

static void header(struct mp_writer *w, uint32_t n, uint8_t fix, uint32_t fix_max, uint8_t b16, uint8_t b32)
{
    if (n <= fix_max)
        put(w, (uint8_t)(fix | n), 0, 0);
    else if (n <= 0xFFFF)
        put(w, b16, n, 2);
    else
        put(w, b32, n, 4);
}

void mp_map(struct mp_writer *w, uint32_t entries)
{
    header(w, entries, 0x80, 15, 0xDE, 0xDF);
}

void mp_array(struct mp_writer *w, uint32_t items)
{
    header(w, items, 0x90, 15, 0xDC, 0xDD);
}

void mp_str(struct mp_writer *w, const char *s)
{
    uint32_t n = (uint32_t)strlen(s);
    if (n <= 31)
        put(w, (uint8_t)(0xA0 | n), 0, 0);
    else if (n <= 0xFF)
        put(w, 0xD9, n, 1);
    else
        put(w, 0xDA, n, 2);
    if ((uint32_t)(w->end - w->p) < n) {
        w->overflow = 1;
        return;
    }
    memcpy(w->p, s, n);
    w->p += n;
}

void mp_uint(struct mp_writer *w, uint64_t v)
{
    if (v < 0x80)
        put(w, (uint8_t)v, 0, 0);
    else if (v <= 0xFF)
        put(w, 0xCC, v, 1);
    else if (v <= 0xFFFF)
        put(w, 0xCD, v, 2);
    else if (v <= 0xFFFFFFFFu)
        put(w, 0xCE, v, 4);
    else
        put(w, 0xCF, v, 8);
}

void mp_int(struct mp_writer *w, int64_t v)
{
    if (v >= 0)
        mp_uint(w, (uint64_t)v);
    else if (v >= -32)
        put(w, (uint8_t)v, 0, 0);                        /* negative fixint */
    else if (v >= -128)
        put(w, 0xD0, (uint64_t)v, 1);
    else if (v >= -32768)
        put(w, 0xD1, (uint64_t)v, 2);
    else if (v >= -2147483648LL)
        put(w, 0xD2, (uint64_t)v, 4);
    else
        put(w, 0xD3, (uint64_t)v, 8);
}

void mp_float(struct mp_writer *w, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    put(w, 0xCB, bits, 8);
}

void mp_reader_init(struct mp_reader *r, const uint8_t *buf, uint32_t size)
{
    r->p = buf;
    r->end = buf + size;
    r->error = 0;
}

static uint64_t take(struct mp_reader *r, int bytes)
{
    uint64_t v = 0;
    if (r->error || r->end - r->p < bytes) {
        r->error = 1;
        return 0;
    }
    for (int i = 0; i < bytes; i++)
        v = v << 8 | *r->p++;
    return v;
}

uint32_t mp_read_map(struct mp_reader *r)
{
    uint8_t t = (uint8_t)take(r, 1);
    if ((t & 0xF0) == 0x80)
        return t & 0x0F;
    if (t == 0xDE)
        return (uint32_t)take(r, 2);
    if (t == 0xDF)
        return (uint32_t)take(r, 4);
    r->error = 1;
    return 0;
}

static void signed_value(struct mp_value *v, int64_t i)
{
    v->kind = MP_INT;
    v->i = i;
}

static void unsigned_value(struct mp_value *v, uint64_t u)
{
    if (u > INT64_MAX) {
        v->kind = MP_UINT;
        v->u = u;
    } else {
        signed_value(v, (int64_t)u);
    }
}

void mp_read_value(struct mp_reader *r, struct mp_value *v)
{
    uint8_t t = (uint8_t)take(r, 1);
    uint32_t len = 0;
    v->kind = MP_NONE;
    if (r->error)
        return;
    if (t < 0x80) {
        signed_value(v, t);
    } else if (t >= 0xE0) {
        signed_value(v, (int8_t)t);
    } else if ((t & 0xE0) == 0xA0 || t == 0xD9 || t == 0xDA || t == 0xDB) {
        len = (t & 0xE0) == 0xA0 ? (t & 0x1Fu) : (uint32_t)take(r, t == 0xD9 ? 1 : t == 0xDA ? 2 : 4);
        if (r->error || (uint32_t)(r->end - r->p) < len) {
            r->error = 1;
            return;
        }
        v->kind = MP_STR;
        v->s = r->p;
        v->len = len;
        r->p += len;
    } else if (t == 0xC2 || t == 0xC3) {
        v->kind = MP_BOOL;
        v->i = t == 0xC3;
    } else if (t >= 0xCC && t <= 0xCF) {
        unsigned_value(v, take(r, 1 << (t - 0xCC)));
    } else if (t >= 0xD0 && t <= 0xD3) {
        int bytes = 1 << (t - 0xD0);
        uint64_t raw = take(r, bytes);
        int shift = 64 - 8 * bytes;                      /* sign-extend from its width */
        signed_value(v, (int64_t)(raw << shift) >> shift);
    } else if (t == 0xCA) {
        uint32_t bits = (uint32_t)take(r, 4);
        float f;
        memcpy(&f, &bits, sizeof f);
        v->kind = MP_FLOAT;
        v->f = f;
    } else if (t == 0xCB) {
        uint64_t bits = take(r, 8);
        v->kind = MP_FLOAT;
        memcpy(&v->f, &bits, sizeof v->f);
    } else {
        v->kind = MP_OTHER;
        r->error = 1;
    }
    if (r->error)
        v->kind = MP_NONE;
}

int mp_str_is(const struct mp_value *v, const char *s)
{
    return v->kind == MP_STR && strlen(s) == v->len && memcmp(v->s, s, v->len) == 0;
}

int mp_same_str(const struct mp_value *a, const struct mp_value *b)
{
    return a->kind == MP_STR && b->kind == MP_STR && a->len == b->len && memcmp(a->s, b->s, a->len) == 0;
}
