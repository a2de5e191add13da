/*
 * mpu6050_stream.ino - stream an MPU-6050 (or MPU-6500/9250, same registers) to AccelCal.
 *
 * Wiring: SDA/SCL to the board's I2C pins, VCC 3.3 V, GND; AD0 low (address 0x68).
 * Serial: 230400 baud (binary at 1 kHz needs 18 kB/s; text at 200 Hz needs ~8 kB/s).
 *
 * Two wire formats, switched at run time by one character sent to the board:
 *   't'  text lines  "t_us,ax,ay,az,temp"  after a header "us,ax,ay,az,temp"  (raw counts, degC)
 *   'b'  AccelCal binary frames (accelcal_frame.h): int16 counts, 0.01 degC, microsecond stamp
 *   '1'..'9'  sample rate 100..900 Hz, '0' 1000 Hz
 * Record with:  accelcal record /dev/ttyACM0?baud=230400 --out session.csv --lsb-per-g 16384
 * (format auto-detected; +-2 g range = 16384 counts per g).
 */
#include <Wire.h>

extern "C" {
#include "accelcal_frame.h"
}

static const uint8_t MPU_ADDR = 0x68;
static bool binary_mode = false;
static uint32_t period_us = 5000;  // 200 Hz
static uint32_t next_us = 0;

static void mpu_write(uint8_t reg, uint8_t value) {
  Wire.beginTransmission(MPU_ADDR);
  Wire.write(reg);
  Wire.write(value);
  Wire.endTransmission();
}

static void print_header() { Serial.print(F("us,ax,ay,az,temp\n")); }

void setup() {
  Serial.begin(230400);
  Wire.begin();
  Wire.setClock(400000);
  mpu_write(0x6B, 0x00);  // PWR_MGMT_1: wake up, internal clock
  mpu_write(0x1A, 0x01);  // CONFIG: DLPF 184 Hz
  mpu_write(0x19, 0x00);  // SMPLRT_DIV: 1 kHz internal rate
  mpu_write(0x1C, 0x00);  // ACCEL_CONFIG: +-2 g (16384 LSB/g)
  print_header();
  next_us = micros();
}

static void handle_command() {
  while (Serial.available() > 0) {
    char c = (char)Serial.read();
    if (c == 'b') {
      binary_mode = true;
    } else if (c == 't') {
      binary_mode = false;
      print_header();
    } else if (c >= '0' && c <= '9') {
      uint32_t hz = (c == '0') ? 1000u : (uint32_t)(c - '0') * 100u;
      period_us = 1000000u / hz;
    }
  }
}

void loop() {
  handle_command();
  uint32_t now = micros();
  if ((int32_t)(now - next_us) < 0) {
    return;
  }
  next_us += period_us;

  Wire.beginTransmission(MPU_ADDR);
  Wire.write(0x3B);  // ACCEL_XOUT_H .. TEMP_OUT_L: 8 bytes, big-endian
  Wire.endTransmission(false);
  if (Wire.requestFrom(MPU_ADDR, (uint8_t)8) != 8) {
    return;
  }
  int16_t ax = (int16_t)((Wire.read() << 8) | Wire.read());
  int16_t ay = (int16_t)((Wire.read() << 8) | Wire.read());
  int16_t az = (int16_t)((Wire.read() << 8) | Wire.read());
  int16_t traw = (int16_t)((Wire.read() << 8) | Wire.read());
  int16_t temp_centi = (int16_t)((int32_t)traw * 100 / 340 + 3653);  // datasheet: raw/340 + 36.53 degC

  if (binary_mode) {
    uint8_t frame[ACCELCAL_MAX_FRAME];
    size_t n = accelcal_encode_frame(frame, ax, ay, az, &temp_centi, &now);
    Serial.write(frame, n);
  } else {
    char line[64];
    int t_abs = abs((int)temp_centi);
    snprintf(line, sizeof line, "%lu,%d,%d,%d,%s%d.%02d\n", (unsigned long)now, ax, ay, az,
             temp_centi < 0 ? "-" : "", t_abs / 100, t_abs % 100);
    Serial.print(line);
  }
}
