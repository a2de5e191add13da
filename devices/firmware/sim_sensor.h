/*
 * sim_sensor.h - the imperfect accelerometer the test boards carry (host_board.c, and the MPU-6050
 * model of simavr_board/simavr_board.c): at rest in a tour of 14 well-spread orientations, seen
 * through its own scale errors, misalignment and offsets, plus noise, in counts at 16384 LSB/g.
 * Both boards share it, so a calibration made on one is right for the other.
 */
#ifndef ACCELCAL_SIM_SENSOR_H
#define ACCELCAL_SIM_SENSOR_H

#include <math.h>
#include <stdint.h>

#define SIM_SENSOR_MOVE_S 0.6

static uint32_t sim_sensor_rng = 12345u;

static double sim_sensor_uniform(void) {
    sim_sensor_rng = sim_sensor_rng * 1664525u + 1013904223u;
    return (sim_sensor_rng >> 8) * (1.0 / 16777216.0);
}

static double sim_sensor_gauss(void) { /* Irwin-Hall: near enough to normal for sensor noise */
    double s = 0;
    int i;
    for (i = 0; i < 12; i++) s += sim_sensor_uniform();
    return s - 6.0;
}

/* Raw counts at time t (s): rests of rest_s seconds, then SIM_SENSOR_MOVE_S moves. */
static void sim_sensor_counts(double t, double rest_s, double raw[3]) {
    static const double tour[14][3] = {
        {0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}, {-1, 0, 0}, {0, -1, 0},
        {0.577, 0.577, 0.577}, {-0.577, 0.577, 0.577}, {0.577, -0.577, 0.577}, {0.577, 0.577, -0.577},
        {-0.577, -0.577, 0.577}, {-0.577, 0.577, -0.577}, {0.577, -0.577, -0.577}, {-0.577, -0.577, -0.577},
    };
    static const double k[3] = {1.021, 0.984, 1.012};
    static const double bias[3] = {310.0, -205.0, 490.0};
    double cycle = rest_s + SIM_SENSOR_MOVE_S, ph = fmod(t, 14 * cycle), g[3], n = 0, w;
    int i = (int)(ph / cycle), j;
    w = (ph - i * cycle - rest_s) / SIM_SENSOR_MOVE_S;
    if (w < 0) w = 0;
    for (j = 0; j < 3; j++) {
        g[j] = tour[i][j] * (1 - w) + tour[(i + 1) % 14][j] * w;
        n += g[j] * g[j];
    }
    n = sqrt(n);
    for (j = 0; j < 3; j++) g[j] /= n;
    g[0] += 0.004 * g[1] - 0.002 * g[2]; /* axis misalignment */
    g[1] += 0.003 * g[2];
    for (j = 0; j < 3; j++) raw[j] = k[j] * g[j] * 16384.0 + bias[j] + 6.0 * sim_sensor_gauss();
}

#endif
