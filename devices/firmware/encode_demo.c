/*
 * encode_demo.c - reads samples as text from stdin, writes AccelCal binary frames to stdout.
 *
 * Each input line: ax ay az [temp_centi_c|-] [timestamp_us|-]   ("-" = not sent)
 * Build: cc -std=c99 -O2 -Wall -Wextra -Werror -Impu6050_stream encode_demo.c mpu6050_stream/accelcal_frame.c
 * (AccelCal's test suite compiles and runs it, then decodes its output with BinaryParser.)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "accelcal_frame.h"

int main(void)
{
    char line[256];
    uint8_t frame[ACCELCAL_MAX_FRAME];
    while (fgets(line, sizeof line, stdin) != NULL) {
        char temp_s[32] = "-", ts_s[32] = "-";
        long ax, ay, az;
        int16_t temp;
        uint32_t ts;
        size_t n;
        int got = sscanf(line, "%ld %ld %ld %31s %31s", &ax, &ay, &az, temp_s, ts_s);
        if (got < 3) {
            continue;
        }
        temp = (int16_t)strtol(temp_s, NULL, 10);
        ts = (uint32_t)strtoul(ts_s, NULL, 10);
        n = accelcal_encode_frame(frame, (int16_t)ax, (int16_t)ay, (int16_t)az,
                                  strcmp(temp_s, "-") != 0 ? &temp : NULL,
                                  strcmp(ts_s, "-") != 0 ? &ts : NULL);
        if (fwrite(frame, 1, n, stdout) != n) {
            return 1;
        }
    }
    return 0;
}
