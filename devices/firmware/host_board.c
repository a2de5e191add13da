/*
 * host_board.c - the example firmware's calibration protocol code (accelcal_protocol.c) run on a
 * computer as a board on a serial line: stdin/stdout are the line (a pty in the tests), an
 * imperfect accelerometer at rest in a tour of orientations is the sensor, a file is the EEPROM.
 *
 *   host_board EEPROM_FILE BOARD_ID [SPEED]
 *
 * It streams "us,ax,ay,az,temp" lines at 200 Hz of board time (SPEED times faster than real
 * time): raw int16 counts at 16384 LSB/g, or, in CAL mode, the corrected g with 6 decimals, as
 * the sketch does. Protocol lines are answered between two sample lines. Restarting it is a
 * reset: the stored calibration comes back from the file. tests/test_board_cli.py runs the same
 * write/verify suite against it as against the simulated board.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <time.h>
#include <unistd.h>

#include "mpu6050_stream/accelcal_protocol.h"

static const char *eeprom_path;

/* A UART with nothing on the other end drops what it sends: so does this (EIO on a pty whose
   other side is closed), instead of stopping. */
static void send_bytes(const char *data, size_t len) {
    while (len > 0) {
        ssize_t n = write(1, data, len);
        if (n < 0) {
            if (errno == EINTR) continue;
            if (errno == EAGAIN) {
                struct timespec ts = {0, 1000000};
                nanosleep(&ts, NULL);
                continue;
            }
            return;
        }
        data += n;
        len -= (size_t)n;
    }
}

static void send_line(void *user, const char *line, size_t len) {
    (void)user;
    send_bytes(line, len);
}

static int store_blob(void *user, const uint8_t *blob, size_t len) {
    char tmp[4096];
    FILE *f;
    (void)user;
    snprintf(tmp, sizeof tmp, "%s.tmp", eeprom_path);
    f = fopen(tmp, "wb");
    if (!f) return -1;
    if (fwrite(blob, 1, len, f) != len) {
        fclose(f);
        return -1;
    }
    if (fclose(f) != 0) return -1;
    return rename(tmp, eeprom_path) == 0 ? 0 : -1;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static uint32_t rng_state = 12345u;
static double uniform(void) {
    rng_state = rng_state * 1664525u + 1013904223u;
    return (rng_state >> 8) * (1.0 / 16777216.0);
}
static double gauss(void) { /* Irwin-Hall: near enough to normal for sensor noise */
    double s = 0;
    int i;
    for (i = 0; i < 12; i++) s += uniform();
    return s - 6.0;
}

/* 14 well-spread rest directions (the faces, then the corners) */
static const double TOUR[14][3] = {
    {0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}, {-1, 0, 0}, {0, -1, 0},
    {0.577, 0.577, 0.577}, {-0.577, 0.577, 0.577}, {0.577, -0.577, 0.577}, {0.577, 0.577, -0.577},
    {-0.577, -0.577, 0.577}, {-0.577, 0.577, -0.577}, {0.577, -0.577, -0.577}, {-0.577, -0.577, -0.577},
};
#define REST_S 1.6
#define MOVE_S 0.8
#define RATE_HZ 200.0

/* the sensor's own errors: raw = K (T g) / lsb + bias, in counts */
static void sensor(double t, double raw[3]) {
    static const double k[3] = {1.021, 0.984, 1.012};
    static const double bias[3] = {310.0, -205.0, 490.0};
    double cycle = REST_S + MOVE_S, ph = fmod(t, 14 * cycle);
    int i = (int)(ph / cycle), j;
    double w = (ph - i * cycle - REST_S) / MOVE_S, g[3], n = 0;
    if (w < 0) w = 0;
    for (j = 0; j < 3; j++) {
        g[j] = TOUR[i][j] * (1 - w) + TOUR[(i + 1) % 14][j] * w;
        n += g[j] * g[j];
    }
    n = sqrt(n);
    g[0] /= n; g[1] /= n; g[2] /= n;
    g[0] += 0.004 * g[1] - 0.002 * g[2]; /* axis misalignment */
    g[1] += 0.003 * g[2];
    for (j = 0; j < 3; j++) raw[j] = k[j] * g[j] * 16384.0 + bias[j] + 6.0 * gauss();
}

int main(int argc, char **argv) {
    static accelcal_proto_t proto;
    uint8_t blob[ACCELCAL_BLOB_SIZE];
    double speed = 1.0, t0, board_t = 0.0;
    FILE *f;
    int header_due = 1;
    if (argc < 3) {
        fprintf(stderr, "usage: host_board EEPROM_FILE BOARD_ID [SPEED]\n");
        return 2;
    }
    eeprom_path = argv[1];
    if (argc > 3) speed = atof(argv[3]);
    if (!(speed > 0)) speed = 1.0;
    accelcal_proto_init(&proto, argv[2], "counts", 16384u, send_line, store_blob, NULL);
    f = fopen(eeprom_path, "rb");
    if (f) {
        size_t n = fread(blob, 1, sizeof blob, f);
        fclose(f);
        accelcal_proto_load(&proto, blob, n);
    }
    t0 = now_s();
    for (;;) {
        fd_set rd;
        struct timeval tv = {0, 2000};
        double due;
        FD_ZERO(&rd);
        FD_SET(0, &rd);
        if (select(1, &rd, NULL, NULL, &tv) > 0) {
            char buf[256];
            ssize_t n = read(0, buf, sizeof buf), i;
            if (n == 0) return 0; /* stdin ended (a pipe): done */
            if (n < 0) { /* nobody on the line (EIO): wait for someone, as a board would */
                struct timespec ts = {0, 10000000};
                nanosleep(&ts, NULL);
                n = 0;
            }
            for (i = 0; i < n; i++) {
                if (!accelcal_proto_feed(&proto, buf[i]) && buf[i] == 't') header_due = 1;
            }
        }
        if (header_due) {
            send_bytes("us,ax,ay,az,temp\n", 17);
            header_due = 0;
        }
        due = (now_s() - t0) * speed;
        while (board_t + 1.0 / RATE_HZ <= due) {
            double raw[3];
            float r[3], g[3];
            char line[96];
            int k;
            board_t += 1.0 / RATE_HZ;
            sensor(board_t, raw);
            for (k = 0; k < 3; k++) r[k] = (float)floor(raw[k] + 0.5);
            if (proto.mode == ACCELCAL_MODE_CAL) {
                char a[3][16];
                accelcal_proto_apply(&proto, r, g);
                for (k = 0; k < 3; k++) accelcal_format_micro(a[k], g[k]);
                snprintf(line, sizeof line, "%lu,%s,%s,%s,25.00\n", (unsigned long)(board_t * 1e6), a[0], a[1], a[2]);
            } else {
                snprintf(line, sizeof line, "%lu,%d,%d,%d,25.00\n", (unsigned long)(board_t * 1e6), (int)r[0],
                         (int)r[1], (int)r[2]);
            }
            send_bytes(line, strlen(line));
        }
    }
}
