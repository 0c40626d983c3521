/*
 * twin_sil.h - the twin's software-in-the-loop wire protocol v1, in C99 (issue 20).
 *
 * The same contract as twin/sil/protocol.py (the Python side; its tests pin the layout byte
 * by byte).  UDP datagrams, every field little-endian, no padding.  This header never
 * relies on struct layout or on the host's byte order: the pack functions write bytes one
 * by one and the unpack functions read them so, on any host.  It assumes only that double
 * is IEEE 754 binary64 stored in the same byte order as uint64_t (every current platform).
 *
 * Header-only: every function is static inline; include it where you need it.
 *
 * A session:
 *   controller -> twin   hello   (a command with k = TWIN_SIL_HELLO_K, no arrays)
 *   twin -> controller   frame 0
 *   controller -> twin   command 0 (k = 0)
 *   twin -> controller   frame 1  (after the physics of period 0 with command 0's codes)
 *   ...                  until a frame with TWIN_SIL_FLAG_LAST: answer it, then stop.
 *
 * A run that ends early (the simulation failed) ends with a frame flagged
 * TWIN_SIL_FLAG_LAST whose n_dac is 0: it wants no command; the controller stops without
 * answering it (its arrays carry no readings).  A last frame with the arm's n_dac is
 * answered.
 *
 * Sensor frame, twin -> controller (TWIN_SIL_FRAME_HEADER_SIZE = 28 bytes, then arrays):
 *   offset  size  field    type   meaning
 *    0       4    magic    4 x u8 "TWS1"
 *    4       2    version  u16    1
 *    6       2    flags    u16    bit 0 (TWIN_SIL_FLAG_LAST): the last frame of the run;
 *                                 bit 1 (TWIN_SIL_FLAG_MISSED): the previous command missed
 *                                 its deadline (real time; the D/A held the code before it)
 *    8       8    k        u64    sample index; t = k / rate
 *   16       8    t        f64    sample time [s]
 *   24       1    n_enc    u8     encoder counts that follow
 *   25       1    n_tach   u8     tachometer codes that follow
 *   26       1    n_brake  u8     brake states that follow
 *   27       1    n_dac    u8     the number of D/A codes the command must carry
 *   28    4 n_enc enc      i32[]  encoder counts per joint, arm order, 0 at the start angle
 *    .   2 n_tach tach     i16[]  tachometer A/D codes per motor (clipped as the A/D clips)
 *    .   n_brake  brake    u8[]   brake state per passive joint as the computer sees it
 *                                 (1 engaged)
 *
 * Command, controller -> twin (TWIN_SIL_COMMAND_HEADER_SIZE = 20 bytes, then arrays):
 *   offset  size  field    type   meaning
 *    0       4    magic    4 x u8 "TWC1"
 *    4       2    version  u16    1
 *    6       2    flags    u16    0 (receivers ignore it)
 *    8       8    k        u64    the sample this command answers; TWIN_SIL_HELLO_K
 *                                 (2^64 - 1) = hello, sent with n_dac = n_brake = 0
 *   16       1    n_dac    u8     D/A codes that follow: the frame's n_dac
 *   17       1    n_brake  u8     brake commands that follow: 0 (no brake command this
 *                                 sample) or the arm's number of brakes
 *   18       2    reserved u16    0 (receivers ignore it)
 *   20   2 n_dac  dac      i16[]  D/A code per motor (the twin clips to the converter's range
 *                                 and counts the clips)
 *    .   n_brake  brake    u8[]   brake command per passive joint (1 engage; the brake's
 *                                 latency applies)
 *
 * The paper's arm: n_enc 2 (shoulder, elbow), n_tach 1, n_brake 1, n_dac 1: a 39-byte frame,
 * a 22-byte command without a brake command (23 with), a 20-byte hello.
 *
 * The twin ignores (and counts, per reason) a datagram that is short, has a wrong magic or
 * version, wrong counts, or answers a k other than the one awaited; the unpack functions
 * below return the same reasons as negative numbers (twin_sil_reason names them).
 */
#ifndef TWIN_SIL_H
#define TWIN_SIL_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define TWIN_SIL_MAGIC_FRAME "TWS1"   /* 4 bytes, no terminator on the wire */
#define TWIN_SIL_MAGIC_COMMAND "TWC1" /* 4 bytes, no terminator on the wire */
#define TWIN_SIL_VERSION 1u
#define TWIN_SIL_HELLO_K UINT64_MAX /* 2^64 - 1 */
#define TWIN_SIL_FLAG_LAST 1u       /* frame flags bit 0 */
#define TWIN_SIL_FLAG_MISSED 2u     /* frame flags bit 1 */

#define TWIN_SIL_FRAME_HEADER_SIZE 28u
#define TWIN_SIL_COMMAND_HEADER_SIZE 20u
#define TWIN_SIL_MAX_COUNT 255u /* every count is a u8 */
/* The largest datagrams (every count 255): receive buffers of this size always suffice. */
#define TWIN_SIL_FRAME_MAX_SIZE (TWIN_SIL_FRAME_HEADER_SIZE + 255u * (4u + 2u + 1u))
#define TWIN_SIL_COMMAND_MAX_SIZE (TWIN_SIL_COMMAND_HEADER_SIZE + 255u * (2u + 1u))

/* Why a datagram is refused (returned negated by the unpack functions); the names are the
 * twin's `rejected` keys and twin.sil.protocol.REASONS. */
#define TWIN_SIL_OK 0
#define TWIN_SIL_E_SHORT 1   /* "short": fewer bytes than the header, or than its counts say */
#define TWIN_SIL_E_MAGIC 2   /* "magic": not the expected magic */
#define TWIN_SIL_E_VERSION 3 /* "version": not version 1 */
#define TWIN_SIL_E_COUNTS 4  /* "counts": bytes beyond the arrays, or counts the receiver
                                refuses (n_dac not the frame's, n_brake neither 0 nor the
                                arm's; a hello during a run) */
#define TWIN_SIL_E_K 5       /* "k": answers another sample (the twin's check) */
#define TWIN_SIL_E_SPACE 6   /* "space": the output buffer is too small (pack functions) */

/* binary64 is required (see the top): a compile error otherwise. */
typedef char twin_sil_double_is_64_bits[sizeof(double) == 8 ? 1 : -1];

/* One sensor frame, decoded (field by field as in the table above). */
typedef struct {
    uint16_t flags;                        /* TWIN_SIL_FLAG_LAST | TWIN_SIL_FLAG_MISSED */
    uint64_t k;                            /* sample index */
    double t;                              /* sample time [s] */
    uint8_t n_enc, n_tach, n_brake, n_dac; /* array lengths; n_dac: the command's */
    int32_t enc[TWIN_SIL_MAX_COUNT];       /* encoder counts, 0 at the start angle */
    int16_t tach[TWIN_SIL_MAX_COUNT];      /* tachometer A/D codes */
    uint8_t brake[TWIN_SIL_MAX_COUNT];     /* brake states (1 engaged) */
} twin_sil_frame;

/* One command, decoded (flags and reserved are always 0 on the wire). */
typedef struct {
    uint64_t k;                       /* the sample answered (TWIN_SIL_HELLO_K: hello) */
    uint8_t n_dac, n_brake;           /* array lengths */
    int16_t dac[TWIN_SIL_MAX_COUNT];  /* D/A codes */
    uint8_t brake[TWIN_SIL_MAX_COUNT]; /* brake commands (1 engage) */
} twin_sil_command;

/* ---- little-endian byte access, independent of the host's order ---- */

static inline void twin_sil_put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v & 0xffu);
    p[1] = (uint8_t)(v >> 8);
}

static inline void twin_sil_put_u32(uint8_t *p, uint32_t v) {
    int i;
    for (i = 0; i < 4; i++) p[i] = (uint8_t)((v >> (8 * i)) & 0xffu);
}

static inline void twin_sil_put_u64(uint8_t *p, uint64_t v) {
    int i;
    for (i = 0; i < 8; i++) p[i] = (uint8_t)((v >> (8 * i)) & 0xffu);
}

static inline uint16_t twin_sil_get_u16(const uint8_t *p) {
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static inline uint32_t twin_sil_get_u32(const uint8_t *p) {
    uint32_t v = 0;
    int i;
    for (i = 3; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

static inline uint64_t twin_sil_get_u64(const uint8_t *p) {
    uint64_t v = 0;
    int i;
    for (i = 7; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}

/* Two's complement to and from the unsigned bits, without implementation-defined casts. */
static inline int32_t twin_sil_i32(uint32_t u) {
    return u <= 0x7fffffffu ? (int32_t)u : (int32_t)(-(int32_t)(~u) - 1);
}

static inline int16_t twin_sil_i16(uint16_t u) {
    return (int16_t)(u <= 0x7fffu ? (int)u : (int)u - 65536);
}

static inline void twin_sil_put_f64(uint8_t *p, double v) {
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    twin_sil_put_u64(p, bits);
}

static inline double twin_sil_get_f64(const uint8_t *p) {
    uint64_t bits = twin_sil_get_u64(p);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

/* ---- sizes ---- */

/* Bytes of a frame with these counts. */
static inline size_t twin_sil_frame_size(unsigned n_enc, unsigned n_tach, unsigned n_brake) {
    return TWIN_SIL_FRAME_HEADER_SIZE + 4u * n_enc + 2u * n_tach + n_brake;
}

/* Bytes of a command with these counts (the hello: 0, 0). */
static inline size_t twin_sil_command_size(unsigned n_dac, unsigned n_brake) {
    return TWIN_SIL_COMMAND_HEADER_SIZE + 2u * n_dac + n_brake;
}

/* The name of a reason (TWIN_SIL_E_SHORT ... TWIN_SIL_E_SPACE, or its negation). */
static inline const char *twin_sil_reason(int reason) {
    static const char *const names[] = {"ok", "short", "magic", "version",
                                        "counts", "k", "space"};
    if (reason < 0) reason = -reason;
    return reason <= TWIN_SIL_E_SPACE ? names[reason] : "unknown";
}

/* ---- sensor frame ---- */

/* Writes `f` into buf[0 .. cap); returns the bytes written, or -TWIN_SIL_E_SPACE. */
static inline long twin_sil_pack_frame(const twin_sil_frame *f, uint8_t *buf, size_t cap) {
    size_t size = twin_sil_frame_size(f->n_enc, f->n_tach, f->n_brake);
    uint8_t *p = buf + TWIN_SIL_FRAME_HEADER_SIZE;
    unsigned i;
    if (cap < size) return -TWIN_SIL_E_SPACE;
    memcpy(buf, TWIN_SIL_MAGIC_FRAME, 4);
    twin_sil_put_u16(buf + 4, TWIN_SIL_VERSION);
    twin_sil_put_u16(buf + 6, f->flags);
    twin_sil_put_u64(buf + 8, f->k);
    twin_sil_put_f64(buf + 16, f->t);
    buf[24] = f->n_enc;
    buf[25] = f->n_tach;
    buf[26] = f->n_brake;
    buf[27] = f->n_dac;
    for (i = 0; i < f->n_enc; i++, p += 4) twin_sil_put_u32(p, (uint32_t)f->enc[i]);
    for (i = 0; i < f->n_tach; i++, p += 2) twin_sil_put_u16(p, (uint16_t)f->tach[i]);
    for (i = 0; i < f->n_brake; i++) *p++ = f->brake[i];
    return (long)size;
}

/* Reads a frame from buf[0 .. len) into `f`; returns TWIN_SIL_OK or -reason
 * (TWIN_SIL_E_SHORT, TWIN_SIL_E_MAGIC, TWIN_SIL_E_VERSION, TWIN_SIL_E_COUNTS: bytes
 * beyond the arrays).  `f` is unspecified on an error. */
static inline int twin_sil_unpack_frame(const uint8_t *buf, size_t len, twin_sil_frame *f) {
    const uint8_t *p = buf + TWIN_SIL_FRAME_HEADER_SIZE;
    size_t size;
    unsigned i;
    if (len < TWIN_SIL_FRAME_HEADER_SIZE) return -TWIN_SIL_E_SHORT;
    if (memcmp(buf, TWIN_SIL_MAGIC_FRAME, 4) != 0) return -TWIN_SIL_E_MAGIC;
    if (twin_sil_get_u16(buf + 4) != TWIN_SIL_VERSION) return -TWIN_SIL_E_VERSION;
    f->flags = twin_sil_get_u16(buf + 6);
    f->k = twin_sil_get_u64(buf + 8);
    f->t = twin_sil_get_f64(buf + 16);
    f->n_enc = buf[24];
    f->n_tach = buf[25];
    f->n_brake = buf[26];
    f->n_dac = buf[27];
    size = twin_sil_frame_size(f->n_enc, f->n_tach, f->n_brake);
    if (len < size) return -TWIN_SIL_E_SHORT;
    if (len > size) return -TWIN_SIL_E_COUNTS;
    for (i = 0; i < f->n_enc; i++, p += 4) f->enc[i] = twin_sil_i32(twin_sil_get_u32(p));
    for (i = 0; i < f->n_tach; i++, p += 2) f->tach[i] = twin_sil_i16(twin_sil_get_u16(p));
    for (i = 0; i < f->n_brake; i++) f->brake[i] = *p++;
    return TWIN_SIL_OK;
}

/* ---- command ---- */

/* Writes `c` into buf[0 .. cap) (flags and reserved 0); returns the bytes written, or
 * -TWIN_SIL_E_SPACE. */
static inline long twin_sil_pack_command(const twin_sil_command *c, uint8_t *buf, size_t cap) {
    size_t size = twin_sil_command_size(c->n_dac, c->n_brake);
    uint8_t *p = buf + TWIN_SIL_COMMAND_HEADER_SIZE;
    unsigned i;
    if (cap < size) return -TWIN_SIL_E_SPACE;
    memcpy(buf, TWIN_SIL_MAGIC_COMMAND, 4);
    twin_sil_put_u16(buf + 4, TWIN_SIL_VERSION);
    twin_sil_put_u16(buf + 6, 0);
    twin_sil_put_u64(buf + 8, c->k);
    buf[16] = c->n_dac;
    buf[17] = c->n_brake;
    twin_sil_put_u16(buf + 18, 0);
    for (i = 0; i < c->n_dac; i++, p += 2) twin_sil_put_u16(p, (uint16_t)c->dac[i]);
    for (i = 0; i < c->n_brake; i++) *p++ = c->brake[i];
    return (long)size;
}

/* Writes the hello (20 bytes) into buf[0 .. cap); returns 20, or -TWIN_SIL_E_SPACE. */
static inline long twin_sil_pack_hello(uint8_t *buf, size_t cap) {
    twin_sil_command hello;
    memset(&hello, 0, sizeof hello);
    hello.k = TWIN_SIL_HELLO_K;
    return twin_sil_pack_command(&hello, buf, cap);
}

/* Reads a command from buf[0 .. len) into `c`; returns TWIN_SIL_OK or -reason
 * (TWIN_SIL_E_SHORT, TWIN_SIL_E_MAGIC, TWIN_SIL_E_VERSION, TWIN_SIL_E_COUNTS: bytes
 * beyond the arrays).  Flags and reserved are ignored.  Whether the counts fit the arm and k the
 * sample awaited is the receiver's check (TWIN_SIL_E_COUNTS, TWIN_SIL_E_K). */
static inline int twin_sil_unpack_command(const uint8_t *buf, size_t len, twin_sil_command *c) {
    const uint8_t *p = buf + TWIN_SIL_COMMAND_HEADER_SIZE;
    size_t size;
    unsigned i;
    if (len < TWIN_SIL_COMMAND_HEADER_SIZE) return -TWIN_SIL_E_SHORT;
    if (memcmp(buf, TWIN_SIL_MAGIC_COMMAND, 4) != 0) return -TWIN_SIL_E_MAGIC;
    if (twin_sil_get_u16(buf + 4) != TWIN_SIL_VERSION) return -TWIN_SIL_E_VERSION;
    c->k = twin_sil_get_u64(buf + 8);
    c->n_dac = buf[16];
    c->n_brake = buf[17];
    size = twin_sil_command_size(c->n_dac, c->n_brake);
    if (len < size) return -TWIN_SIL_E_SHORT;
    if (len > size) return -TWIN_SIL_E_COUNTS;
    for (i = 0; i < c->n_dac; i++, p += 2) c->dac[i] = twin_sil_i16(twin_sil_get_u16(p));
    for (i = 0; i < c->n_brake; i++) c->brake[i] = *p++;
    return TWIN_SIL_OK;
}

#endif /* TWIN_SIL_H */
