/*
 * header_check.c - runs an AccelCal C header's apply functions on an AVR, for the simulator.
 *
 * Built by devices/firmware_build.py with two generated files next to it:
 *   cal.h     the header exported with device name "cal" (cal_apply, cal_apply_i16)
 *   inputs.h  HEADER_CHECK_N raw int16 readings, header_check_inputs[N][3] in flash
 * For each reading it calls the float path, the int16 path and the 64-bit fixed-point path
 * (each through a noinline function, so the call is really made) and writes the results to
 * GPIOR0, byte by byte, low byte first: 3 floats (IEEE single), 3 int32, 3 int32. Around every
 * call it writes a marker to GPIOR1: 1/2 around the float call, 3/4 around the int16 call, 5/6
 * around an empty call (the cost of the call itself), 7/8 around the 64-bit call. The simulator harness (simavr_run.c) stamps each marker with the cycle
 * counter. At the end the program stops (cli; sleep), which ends the simulation.
 * -DHEADER_CHECK_ONLY=1 (float), 2 (int16) or 3 (64-bit) keeps one path only (to measure its size).
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <string.h>

#include "cal.h"
#include "inputs.h"

#ifndef HEADER_CHECK_ONLY
#define HEADER_CHECK_ONLY 0
#endif
#define WITH_FLOAT (HEADER_CHECK_ONLY == 0 || HEADER_CHECK_ONLY == 1)
#define WITH_I16 (HEADER_CHECK_ONLY == 0 || HEADER_CHECK_ONLY == 2)
#define WITH_Q (HEADER_CHECK_ONLY == 0 || HEADER_CHECK_ONLY == 3)

#if WITH_FLOAT
static void __attribute__((noinline)) run_float(const float raw[3], float out[3]) { cal_apply(raw, out); }
#endif

#if WITH_Q
static void __attribute__((noinline)) run_q(const int32_t raw[3], int32_t out[3]) { cal_apply_q(raw, out); }
#endif

#if WITH_I16
static void __attribute__((noinline)) run_i16(const int16_t raw[3], int32_t out[3]) { cal_apply_i16(raw, out); }
#endif

static void __attribute__((noinline)) run_empty(const int16_t raw[3], int32_t out[3])
{
    __asm__ volatile("" : : "r"(raw), "r"(out) : "memory");
}

static void send(const void *data, uint8_t n)
{
    const uint8_t *p = (const uint8_t *)data;
    uint8_t i;
    for (i = 0; i < n; i++) {
        GPIOR0 = p[i];
    }
}

int main(void)
{
    uint16_t k;
    for (k = 0; k < HEADER_CHECK_N; k++) {
        int16_t raw[3];
        float outf[3];
        int32_t outi[3];
        int32_t outq[3];
        memcpy_P(raw, header_check_inputs[k], sizeof raw);
        memset(outf, 0, sizeof outf);
        memset(outi, 0, sizeof outi);
        memset(outq, 0, sizeof outq);
#if WITH_FLOAT
        const float rawf[3] = {(float)raw[0], (float)raw[1], (float)raw[2]};
        GPIOR1 = 1;
        run_float(rawf, outf);
        GPIOR1 = 2;
#endif
#if WITH_I16
        GPIOR1 = 3;
        run_i16(raw, outi);
        GPIOR1 = 4;
#endif
        GPIOR1 = 5;
        run_empty(raw, outi);
        GPIOR1 = 6;
#if WITH_I16
        run_i16(raw, outi);
#endif
#if WITH_Q
        {
            const int32_t raw32[3] = {raw[0], raw[1], raw[2]};
            GPIOR1 = 7;
            run_q(raw32, outq);
            GPIOR1 = 8;
        }
#endif
        send(outf, sizeof outf);
        send(outi, sizeof outi);
        send(outq, sizeof outq);
    }
    cli();
    sleep_enable();
    sleep_cpu();
    return 0;
}
