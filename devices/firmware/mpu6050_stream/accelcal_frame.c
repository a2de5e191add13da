/* accelcal_frame.c - see accelcal_frame.h for the frame layout. Portable C99. */
#include "accelcal_frame.h"

uint16_t accelcal_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    int bit;
    for (i = 0; i < len; ++i) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (bit = 0; bit < 8; ++bit) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static size_t put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
    return 2;
}

size_t accelcal_encode_frame(uint8_t *out, int16_t ax, int16_t ay, int16_t az,
                             const int16_t *temp_centi_c, const uint32_t *timestamp_us)
{
    size_t n = 4;
    uint8_t type = ACCELCAL_TYPE_BASE;
    uint16_t crc;
    out[0] = ACCELCAL_SYNC0;
    out[1] = ACCELCAL_SYNC1;
    n += put_u16(out + n, (uint16_t)ax);
    n += put_u16(out + n, (uint16_t)ay);
    n += put_u16(out + n, (uint16_t)az);
    if (temp_centi_c != NULL) {
        type |= ACCELCAL_FLAG_TEMP;
        n += put_u16(out + n, (uint16_t)*temp_centi_c);
    }
    if (timestamp_us != NULL) {
        uint32_t ts = *timestamp_us;
        type |= ACCELCAL_FLAG_TIME;
        n += put_u16(out + n, (uint16_t)(ts & 0xFFFFu));
        n += put_u16(out + n, (uint16_t)(ts >> 16));
    }
    out[2] = (uint8_t)(n - 4);
    out[3] = type;
    crc = accelcal_crc16(out + 2, n - 2);
    n += put_u16(out + n, crc);
    return n;
}
