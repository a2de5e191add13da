/*
 * accelcal_frame.h - portable C encoder of AccelCal binary frames (C99, no allocation, no libc I/O).
 *
 * Frame (all multi-byte fields little-endian):
 *   offset size field
 *   0      2    sync 0xA5 0x5A
 *   2      1    length L = payload bytes (6, 8, 10 or 12)
 *   3      1    type 0x10 | flags   (bit0: temperature present, bit1: timestamp present)
 *   4      L    payload: int16 ax, ay, az (raw counts)
 *                        [int16 temperature, 0.01 degC per count]   (bit0)
 *                        [uint32 timestamp, microseconds]            (bit1)
 *   4+L    2    CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over bytes 2..4+L-1, low byte first
 *
 * A frame is at most ACCELCAL_MAX_FRAME (18) bytes. The receiver (AccelCal's BinaryParser)
 * resynchronises on the next sync after any damaged frame.
 */
#ifndef ACCELCAL_FRAME_H
#define ACCELCAL_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ACCELCAL_SYNC0 0xA5u
#define ACCELCAL_SYNC1 0x5Au
#define ACCELCAL_TYPE_BASE 0x10u
#define ACCELCAL_FLAG_TEMP 0x01u
#define ACCELCAL_FLAG_TIME 0x02u
#define ACCELCAL_MAX_FRAME 18u

/* CRC-16/CCITT-FALSE of len bytes (crc16("123456789") == 0x29B1). */
uint16_t accelcal_crc16(const uint8_t *data, size_t len);

/*
 * Encode one sample into out (room for ACCELCAL_MAX_FRAME bytes). temp_centi_c and
 * timestamp_us may be NULL when the board does not send them. Returns the frame length.
 */
size_t accelcal_encode_frame(uint8_t *out, int16_t ax, int16_t ay, int16_t az,
                             const int16_t *temp_centi_c, const uint32_t *timestamp_us);

#ifdef __cplusplus
}
#endif

#endif /* ACCELCAL_FRAME_H */
