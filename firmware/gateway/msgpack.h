/* The few MessagePack shapes of the link's messages (the MessagePack specification,
   github.com/msgpack/msgpack/blob/master/spec.md): maps with string keys, strings,
   integers, float64, arrays. The writer picks the shortest encoding of an integer as
   msgpack-python does, so a message is byte for byte what the Python nodes would send. */
#ifndef MSGPACK_H
#define MSGPACK_H
#include <stdint.h>

struct mp_writer {
    uint8_t *p, *end;
    int overflow;                 /* set when a write did not fit: the message is not sent */
};

void mp_writer_init(struct mp_writer *w, uint8_t *buf, uint32_t size);
void mp_map(struct mp_writer *w, uint32_t entries);
void mp_array(struct mp_writer *w, uint32_t items);
void mp_str(struct mp_writer *w, const char *s);
void mp_int(struct mp_writer *w, int64_t v);
void mp_uint(struct mp_writer *w, uint64_t v);
void mp_float(struct mp_writer *w, double v);

enum mp_kind { MP_NONE, MP_INT, MP_UINT, MP_FLOAT, MP_STR, MP_BOOL, MP_OTHER };

struct mp_value {
    enum mp_kind kind;
    int64_t i;                    /* MP_INT (and MP_BOOL: 0 or 1) */
    uint64_t u;                   /* MP_UINT: a positive integer past INT64_MAX */
    double f;                     /* MP_FLOAT (float32 widened) */
    const uint8_t *s;             /* MP_STR */
    uint32_t len;
};

struct mp_reader {
    const uint8_t *p, *end;
    int error;                    /* set on truncated or unsupported input; sticky */
};

void mp_reader_init(struct mp_reader *r, const uint8_t *buf, uint32_t size);
/* a map header: its entry count, or error */
uint32_t mp_read_map(struct mp_reader *r);
/* a scalar; nil, arrays, maps, bin and ext are MP_OTHER and set error (no link command has them) */
void mp_read_value(struct mp_reader *r, struct mp_value *v);
int mp_str_is(const struct mp_value *v, const char *s);
int mp_same_str(const struct mp_value *a, const struct mp_value *b);

#endif
