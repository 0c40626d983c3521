/*
 * smc_client.c - the paper's sliding-mode controller on raw counts, as the rig's 80486 ran
 * it, against a `twin serve` over the SIL wire protocol v1 (twin_sil.h; issue 20).
 *
 *   make && ./smc_client HOST PORT [SPIN_US]   (e.g. after `twin serve tracking`; SPIN_US:
 *                                              poll this long before blocking, default 1000)
 *   ./smc_client --constants              (prints the derived constants, C99 hex floats)
 *
 * It sends a hello, then answers every sensor frame with one D/A code: counts to radians,
 * the tachometer code to rad/s, the elbow rate as the backward difference of the elbow
 * encoder through the 25 Hz 2nd-order Butterworth, eq. (45)'s reference, eqs. (48)-(49) on
 * the nominal model of eq. (39), the torque to a D/A code.  No brake command (n_brake = 0):
 * the `tracking` scenario never commands the brake and `smc` has no brake_command.  It
 * prints nothing per sample; after answering the frame flagged last it exits 0; a frame
 * flagged last with n_dac = 0 (the run ended early) it does not answer and exits 0; after
 * 1 s without a frame it prints one line and exits 1.
 *
 * Bit for bit.  The aim is the same D/A code as the twin's in-process `smc` on the paper's
 * arm in `tracking` (tests/test_sil_c.py checks it sample by sample), so every expression
 * below is the Python source's, term by term in its evaluation order, in double:
 *   - each number is read from the source cited beside it, never a rounded copy;
 *   - no fused multiply-add: `-std=c99` makes GCC's -ffp-contract=off (ISO C), and clang
 *     gets the pragma below; the twin's kernels are numba without fastmath (twin/kernel.py);
 *   - the C library's cos, sin, tan and pow, the functions CPython and numba call on this
 *     machine; the start-up constants go through `libm_*` below so the compiler cannot fold
 *     them at compile time (its constant folding is correctly rounded, the library's not
 *     always) nor rewrite pow(x, 2.0) as x * x (CPython's float ** 2 calls pow()).
 *
 * Other arms, other scenarios: the numbers below are the paper's arm in `tracking` (start
 * pose 0).  The encoder counts are each counter's reading relative to its reading at the
 * start, floor(theta / res) - floor(theta0 / res) (docs/sil.md); the angle is then
 * (count + floor(theta0 / res)) * res, which is the twin's reading to the bit.  With
 * theta0 = 0, as here, that is count * res.
 */
#define _POSIX_C_SOURCE 200112L

#include <errno.h>
#include <math.h>
#include <netdb.h>
#include <poll.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/types.h>
#include <unistd.h>

#include "twin_sil.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* math.pi (C99 has no M_PI): the decimal expansion parses to the same double. */
#define PI 3.14159265358979323846

/* ---- the arm: models/paper.toml (Table 1 and Sec V.A) ---- */
static const double M1 = 0.874;      /* [[link]] 1 mass: Table 1 m1 [kg] */
static const double L1 = 0.397;      /* [[link]] 1 length: Table 1 l1 [m] */
static const double LC1 = 0.1985;    /* [[link]] 1 com: Table 1 l1c [m] */
static const double I1 = 0.1148;     /* [[link]] 1 inertia: Table 1 I1 [kg m^2] */
static const double M3 = 2.857;      /* [[link]] 1 tip_mass: Table 1 m3, the brake [kg] */
static const double M2 = 0.836;      /* [[link]] 2 mass: Table 1 m2 [kg] */
static const double L2 = 0.305;      /* [[link]] 2 length: Table 1 l2 [m] */
static const double LC2 = 0.1525;    /* [[link]] 2 com: Table 1 l2c [m] */
static const double I2 = 0.0065;     /* [[link]] 2 inertia: Table 1 I2 [kg m^2] */
static const double ENCODER_COUNTS = 1000.0; /* [[joint]] shoulder/elbow encoder_counts */
static const double GEAR = 64.0;     /* [[joint]] shoulder gear (harmonic drive 64:1) */
static const double RATED_TORQUE = 229.5851712; /* [[joint]] shoulder rated_torque [N m] */
static const int DAC_BITS = 12;      /* [[joint]] shoulder dac_bits (DT2811 D/A) */
static const double TACH_RESOLUTION = 0.0005411; /* [[joint]] shoulder tach_resolution [rad/s] */

/* ---- the rig's computer: twin/plant/config.py PlantConfig defaults ---- */
static const double SAMPLE_RATE_HZ = 2900.0; /* SAMPLE_RATE_HZ (Sec V.A, 2.9 kHz) */
static const double VELOCITY_FILTER_HZ = 25.0; /* velocity_filter_hz */

/* ---- the law: controllers/passive.py, SlidingMode's defaults (Sec IV) ---- */
static const double LAMBDA = 10.0;    /* LAMBDA [1/s] */
static const double PHI = 2.0;        /* PHI [rad/s] */
static const double ETA = 40.0;       /* ETA [rad/s^2] */
static const double UPSILON_F = 0.5;  /* UPSILON_F */
static const double UPSILON_B = 0.2;  /* UPSILON_B */
static const double B_FLOOR_FRACTION = 0.05; /* B_FLOOR_FRACTION of |b(q = 0)| */

/* ---- the reference: eq. (45), controllers/references.py EQ45_AMPLITUDE, EQ45_OMEGA; the
 * tracking scenario (twin/scenarios/registry.py tracking_reference: the elbow has no range
 * in models/paper.toml, so A stays pi / 4) ---- */
#define EQ45_AMPLITUDE (PI / 4)
#define EQ45_OMEGA PI

/* ---- the start: twin/scenarios/registry.py, tracking's initial_state (z, q, zd, qd) =
 * (0, 0, 0, 0) (Scenario's default) ---- */
static const double Q0 = 0.0, QD0 = 0.0;

/* The C library's functions, called at run time (see the top). */
static double (*volatile libm_pow)(double, double) = pow;
static double (*volatile libm_tan)(double) = tan;

/* Everything derived once, each line the Python expression it mirrors. */
typedef struct {
    double enc_res, tach_res, torque_per_code;
    double a, h22, h11c, b_floor;          /* the nominal model's rows (arm_rows) */
    double kf, kn, k0, inv_phi;            /* SlidingMode's folded gains */
    double b0, b2, a1, a2, b0_rate;        /* the Butterworth */
    double ref_a, ref_w, rate_gain, acc_gain; /* CosineTracking */
} constants;

/* The law's state between samples: the elbow filter (twin/rig/computer.py RateFilter). */
typedef struct {
    double prev, s1, s2;
} filter_state;

/* twin/plant/dynamics.py reduced1 (with entries1): eq. (39)'s (f, b) at one state. */
static void reduced1(const constants *c, double q, double zd, double qd, double *f, double *b) {
    double ac = c->a * cos(q);
    double h21 = ac + c->h22, h11 = c->h11c + 2.0 * ac, h = c->a * sin(q);
    double den = h21 * h21 - h11 * c->h22; /* H21 (H12 - H11 H22 / H21) = -det H */
    *f = h * (h11 * zd * zd + h21 * (2.0 * zd + qd) * qd) / den;
    *b = h21 / den;
}

static void derive(constants *c) {
    double m2, lc2, i2, f, b, k, norm, sqrt2 = sqrt(2.0), one_minus_ub;
    /* twin/rig/sensors.py Sensors: 2.0 * math.pi / encoder_counts */
    c->enc_res = 2.0 * PI / ENCODER_COUNTS;
    c->tach_res = TACH_RESOLUTION;
    /* twin/rig/actuator.py CommandPath: torque_max / 2 ** (bits - 1), torque_max = gear *
     * ctrl_max (twin/plant/mjcf.py Handles.torque_maxes) and ctrl_max = rated_torque / gear
     * (twin/plant/generate.py, the motor's ctrlrange) */
    c->torque_per_code = GEAR * (RATED_TORQUE / GEAR) / libm_pow(2.0, DAC_BITS - 1);
    /* twin/plant/nominal.py read_params: link 2 with its empty payload through
     * twin/plant/params.py combine_link(m2, lc2, I2, 0.0, l2, 0.0) */
    m2 = M2 + 0.0;
    lc2 = (M2 * LC2 + 0.0 * L2) / m2;
    i2 = I2 + M2 * libm_pow(LC2 - lc2, 2.0) + 0.0 + 0.0 * libm_pow(L2 - lc2, 2.0);
    /* twin/plant/params.py ArmParams.coupling, h22, h11_const */
    c->a = m2 * L1 * lc2;
    c->h22 = m2 * libm_pow(lc2, 2.0) + i2;
    c->h11c = M1 * libm_pow(LC1, 2.0) + I1 + m2 * (libm_pow(L1, 2.0) + libm_pow(lc2, 2.0)) + i2 +
              M3 * libm_pow(L1, 2.0);
    /* controllers/passive.py _PassiveLaw: B_FLOOR_FRACTION * |b(0, 0, 0)| */
    reduced1(c, 0.0, 0.0, 0.0, &f, &b);
    c->b_floor = B_FLOOR_FRACTION * fabs(b);
    /* controllers/passive.py SlidingMode: k = kf |f| + kn |x| + k0, 1 - upsilon_b folded */
    one_minus_ub = 1.0 - UPSILON_B;
    c->kf = UPSILON_F / one_minus_ub;
    c->kn = UPSILON_B / one_minus_ub;
    c->k0 = ETA / one_minus_ub;
    c->inv_phi = 1.0 / PHI;
    /* twin/rig/computer.py butterworth2(cutoff, rate) and RateFilter.b0_rate = b0 * rate */
    k = libm_tan(PI * VELOCITY_FILTER_HZ / SAMPLE_RATE_HZ);
    norm = 1.0 / (1.0 + sqrt2 * k + k * k);
    c->b0 = k * k * norm;
    c->b2 = c->b0;
    c->a1 = 2.0 * (k * k - 1.0) * norm;
    c->a2 = (1.0 - sqrt2 * k + k * k) * norm;
    c->b0_rate = c->b0 * SAMPLE_RATE_HZ;
    /* controllers/references.py CosineTracking(amplitude, omega) */
    c->ref_a = EQ45_AMPLITUDE;
    c->ref_w = EQ45_OMEGA;
    c->rate_gain = -c->ref_a * c->ref_w;
    c->acc_gain = -c->ref_a * c->ref_w * c->ref_w;
}

/* twin/rig/computer.py RateFilter.reset: the filter at steady state at the start pose. */
static void reset(const constants *c, filter_state *s) {
    s->prev = floor(Q0 / c->enc_res) * c->enc_res;
    s->s1 = QD0 * (1.0 - c->b0);
    s->s2 = QD0 * (c->b2 - c->a2);
}

/* One sample: encoder counts (shoulder, elbow), the tachometer code and the sample time
 * [s] -> the D/A code. */
static int16_t smc(const constants *c, filter_state *s, int32_t elbow_count, int16_t tach_code,
                   double t) {
    double q, zd, d, qd, x, cx, q_ref, qd_ref, qdd_ref, e, ed, f, b, sl, nominal, k, sat, u, code;
    /* the encoder: twin/rig/sensors.py _encoders_and_signal, floor(theta / res) * res with
     * the count the frame carries (zero at the start angle, Q0 = 0) */
    q = (double)elbow_count * c->enc_res;
    /* the tachometer: twin/rig/sensors.py _converter, rint(signal / res) * res clipped; the clipped
     * code times res is the same double (res > 0) */
    zd = (double)tach_code * c->tach_res;
    /* the elbow rate: twin/rig/computer.py _filter's biquad (DF2T, b0 * rate folded into d) */
    d = (q - s->prev) * c->b0_rate;
    s->prev = q;
    qd = d + s->s1;
    s->s1 = (d * 2.0 + s->s2) - qd * c->a1;
    s->s2 = d - qd * c->a2;
    /* eq. (45): controllers/references.py _cosine at t (twin/sim/engine.py: t = k / rate) */
    x = t * c->ref_w;
    cx = cos(x);
    q_ref = cx * c->ref_a - c->ref_a;
    qd_ref = sin(x) * c->rate_gain;
    qdd_ref = cx * c->acc_gain;
    /* controllers/passive.py _errors_and_model: e, e', s and eq. (39)'s f, b floored */
    e = q - q_ref;
    ed = qd - qd_ref;
    reduced1(c, q, zd, qd, &f, &b);
    if (fabs(b) < c->b_floor) b = copysign(c->b_floor, b == 0.0 ? -1.0 : b);
    sl = e * LAMBDA + ed;
    /* controllers/passive.py _sliding_mode: eqs. (48)-(49) */
    nominal = qdd_ref - f;
    nominal -= LAMBDA * ed;
    k = fabs(f) * c->kf;
    k += c->kn * fabs(nominal);
    k += c->k0;
    sat = sl * c->inv_phi; /* np.minimum(np.maximum(x, -1), 1): a NaN stays NaN */
    if (sat < -1.0) sat = -1.0;
    if (sat > 1.0) sat = 1.0;
    nominal -= k * sat;
    u = nominal / b;
    /* twin/rig/actuator.py _convert: rint(u / torque_per_code); the twin clips to the
     * converter's 12 bits (and counts the clip), the wire carries an int16 */
    code = rint(u / c->torque_per_code);
    if (code != code) return 0; /* NaN: the in-process run fails there; send 0 */
    if (code < -32768.0) return INT16_MIN;
    if (code > 32767.0) return INT16_MAX;
    return (int16_t)code;
}

static int print_constants(const constants *c) {
    printf("enc_res %a\ntach_res %a\ntorque_per_code %a\n", c->enc_res, c->tach_res,
           c->torque_per_code);
    printf("a %a\nh22 %a\nh11c %a\nb_floor %a\n", c->a, c->h22, c->h11c, c->b_floor);
    printf("kf %a\nkn %a\nk0 %a\ninv_phi %a\n", c->kf, c->kn, c->k0, c->inv_phi);
    printf("b0 %a\na1 %a\na2 %a\nb0_rate %a\n", c->b0, c->a1, c->a2, c->b0_rate);
    printf("ref_a %a\nref_w %a\nrate_gain %a\nacc_gain %a\n", c->ref_a, c->ref_w, c->rate_gain,
           c->acc_gain);
    return 0;
}

/* A UDP socket connected to HOST:PORT (datagrams from elsewhere are not delivered), with a
 * 1 s receive timeout; -1 with one line on stderr if that fails. */
static int open_socket(const char *host, const char *port) {
    struct addrinfo hints, *found, *ai;
    struct timeval timeout;
    int fd = -1, rc;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    rc = getaddrinfo(host, port, &hints, &found);
    if (rc != 0) {
        fprintf(stderr, "smc_client: %s:%s: %s\n", host, port, gai_strerror(rc));
        return -1;
    }
    for (ai = found; ai != NULL; ai = ai->ai_next) {
        fd = socket(ai->ai_family, ai->ai_socktype, ai->ai_protocol);
        if (fd < 0) continue;
        if (connect(fd, ai->ai_addr, ai->ai_addrlen) == 0) break;
        close(fd);
        fd = -1;
    }
    freeaddrinfo(found);
    if (fd < 0) {
        fprintf(stderr, "smc_client: cannot reach %s:%s: %s\n", host, port, strerror(errno));
        return -1;
    }
    timeout.tv_sec = 1;
    timeout.tv_usec = 0;
    if (setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout) != 0) {
        fprintf(stderr, "smc_client: setsockopt: %s\n", strerror(errno));
        close(fd);
        return -1;
    }
    return fd;
}

/* Polls the socket for up to spin_us before the blocking recv: the twin's next frame then
 * costs no scheduler wake-up (tens of us on an idle virtual machine), at the price of a busy
 * core while waiting (0: block at once; twin serve's --spin-us, docs/sil.md). */
static ssize_t receive(int fd, uint8_t *buf, size_t size, long spin_us) {
    struct timespec t0, now;
    struct pollfd ready;
    ready.fd = fd;
    ready.events = POLLIN;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        ready.revents = 0;
        if (poll(&ready, 1, 0) > 0) break;
        clock_gettime(CLOCK_MONOTONIC, &now);
        if ((now.tv_sec - t0.tv_sec) * 1000000L + (now.tv_nsec - t0.tv_nsec) / 1000L >= spin_us)
            break;
    }
    return recv(fd, buf, size, 0);
}

static int send_all(int fd, const uint8_t *buf, long size) {
    if (send(fd, buf, (size_t)size, 0) != (ssize_t)size) {
        fprintf(stderr, "smc_client: send: %s\n", strerror(errno));
        return -1;
    }
    return 0;
}

int main(int argc, char **argv) {
    constants c;
    filter_state state;
    twin_sil_frame frame;
    twin_sil_command command;
    uint8_t in[TWIN_SIL_FRAME_MAX_SIZE + 1], out[TWIN_SIL_COMMAND_MAX_SIZE];
    long out_size = 0;
    uint64_t last_k = 0;
    int fd, answered = 0;
    long spin_us = 1000; /* as twin serve's --spin-us default */

    derive(&c);
    if (argc == 2 && strcmp(argv[1], "--constants") == 0) return print_constants(&c);
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: smc_client HOST PORT [SPIN_US] | smc_client --constants\n");
        return 2;
    }
    if (argc == 4) spin_us = strtol(argv[3], NULL, 10);
    reset(&c, &state);
    fd = open_socket(argv[1], argv[2]);
    if (fd < 0) return 1;
    out_size = twin_sil_pack_hello(out, sizeof out);
    if (send_all(fd, out, out_size) != 0) return 1;
    memset(&command, 0, sizeof command);
    command.n_dac = 1;   /* the shoulder motor */
    command.n_brake = 0; /* no brake command (see the top) */
    for (;;) {
        ssize_t got = receive(fd, in, sizeof in, spin_us);
        if (got < 0) {
            if (errno == EINTR) continue;
            if (errno == EAGAIN || errno == EWOULDBLOCK) {
                if (answered)
                    fprintf(stderr, "smc_client: no frame for 1.0 s after sample %llu\n",
                            (unsigned long long)last_k);
                else
                    fprintf(stderr, "smc_client: no frame for 1.0 s after the hello\n");
            } else if (errno == ECONNREFUSED) {
                fprintf(stderr, "smc_client: %s:%s refused the datagrams (no twin serve "
                        "listening there?)\n", argv[1], argv[2]);
            } else {
                fprintf(stderr, "smc_client: recv: %s\n", strerror(errno));
            }
            return 1;
        }
        if (twin_sil_unpack_frame(in, (size_t)got, &frame) != TWIN_SIL_OK) continue; /* not a
                                                                 frame: ignored, as the twin */
        /* The run ended early (the simulation failed): a last frame with n_dac = 0 wants no
         * command.  Stop without answering. */
        if ((frame.flags & TWIN_SIL_FLAG_LAST) && frame.n_dac == 0) return 0;
        /* A repeated frame gets the same answer again, an older one none.  A frame after a
         * gap (a lost datagram) is computed as the next sample, as the rig's computer would:
         * the backward difference then spans the gap.  TWIN_SIL_FLAG_MISSED changes
         * nothing here: the twin's D/A held the previous code, the law keeps its state. */
        if (answered && frame.k <= last_k) {
            if (frame.k == last_k && send_all(fd, out, out_size) != 0) return 1;
            continue;
        }
        if (frame.n_enc != 2 || frame.n_tach != 1 || frame.n_dac != 1) {
            fprintf(stderr,
                    "smc_client: frame %llu has %u encoders, %u tachometers, %u D/As; the "
                    "paper's arm has 2, 1, 1\n",
                    (unsigned long long)frame.k, frame.n_enc, frame.n_tach, frame.n_dac);
            return 1;
        }
        command.k = frame.k;
        command.dac[0] = smc(&c, &state, frame.enc[1], frame.tach[0], frame.t);
        out_size = twin_sil_pack_command(&command, out, sizeof out);
        if (send_all(fd, out, out_size) != 0) return 1;
        last_k = frame.k;
        answered = 1;
        if (frame.flags & TWIN_SIL_FLAG_LAST) return 0;
    }
}
