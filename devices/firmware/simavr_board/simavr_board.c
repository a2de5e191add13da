/*
 * simavr_board.c - the example sketch's ATmega328P binary run on simavr as a whole board: an
 * MPU-6050 register model on its I2C bus, its UART on a pseudo-terminal, its EEPROM in a file.
 *
 *   simavr_board SKETCH.elf EEPROM_FILE LINK [REST_S]
 *
 * LINK becomes a symlink to the pty (open it like a serial port: `accelcal record LINK ...`).
 * The MPU-6050 at I2C address 0x68 answers register writes and burst reads (auto-increment);
 * ACCEL_XOUT_H..TEMP_OUT_L (0x3B..0x42) hold what the sensor of ../sim_sensor.h reads at that
 * simulated time: gravity in a tour of 14 well-spread orientations (rests of REST_S seconds,
 * default 1.6), seen through the sensor's own errors plus noise, at 16384 LSB/g; so a host can
 * find rests, calibrate and verify, and a calibration made on host_board.c fits this board too.
 * The EEPROM is loaded from EEPROM_FILE at start and written back whenever it changes:
 * restarting this program is a power cycle that keeps what the firmware stored.
 * Build: cc -I/usr/include/simavr simavr_board.c -lsimavr -lm -lutil  (Debian: libsimavr-dev)
 */
#define _DEFAULT_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pty.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_twi.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"
#include "sim_irq.h"

#include "../sim_sensor.h"

#define FREQ 16000000UL
#define MPU_ADDR 0x68
#define EE_SIZE 1024

static avr_t *avr;
static int master = -1;
static volatile sig_atomic_t stop;
static uint8_t ee_saved[EE_SIZE];
static const char *ee_path;
static double rest_s = 1.6;

/* ---- the MPU-6050 ------------------------------------------------------------------------ */

static uint8_t regs[128];
static uint8_t reg_ptr;
static int selected, n_written;
static avr_irq_t *mpu_irq;

static void put16(int reg, double v) {
    long c = lround(v);
    if (c > 32767) c = 32767;
    if (c < -32768) c = -32768;
    regs[reg] = (uint8_t)(((uint16_t)(int16_t)c) >> 8);
    regs[reg + 1] = (uint8_t)((uint16_t)(int16_t)c & 0xFF);
}

/* A new conversion: what the registers hold when the firmware starts a burst read. */
static void sample(void) {
    double raw[3];
    int j;
    sim_sensor_counts((double)avr->cycle / FREQ, rest_s, raw);
    for (j = 0; j < 3; j++) put16(0x3B + 2 * j, raw[j]);
    put16(0x41, (25.0 - 36.53) * 340.0); /* 25 degC */
}

static void mpu_hook(struct avr_irq_t *irq, uint32_t value, void *param) {
    avr_twi_msg_irq_t v;
    (void)irq;
    (void)param;
    v.u.v = value;
    if (v.u.twi.msg & TWI_COND_STOP) selected = 0;
    if (v.u.twi.msg & TWI_COND_START) {
        selected = 0;
        if ((v.u.twi.addr >> 1) == MPU_ADDR) {
            selected = v.u.twi.addr;
            n_written = 0;
            if (v.u.twi.addr & 1) sample(); /* a read: a fresh conversion */
            avr_raise_irq(mpu_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, selected, 1));
        }
    }
    if (!selected) return;
    if (v.u.twi.msg & TWI_COND_WRITE) {
        avr_raise_irq(mpu_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, selected, 1));
        if (n_written++ == 0) {
            reg_ptr = v.u.twi.data & 0x7F;
        } else {
            regs[reg_ptr] = v.u.twi.data;
            reg_ptr = (reg_ptr + 1) & 0x7F;
        }
    }
    if (v.u.twi.msg & TWI_COND_READ) {
        avr_raise_irq(mpu_irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, selected, regs[reg_ptr]));
        reg_ptr = (reg_ptr + 1) & 0x7F;
    }
}

static void attach_mpu(void) {
    static const char *names[2] = {"32<mpu.in", "8>mpu.out"};
    mpu_irq = avr_alloc_irq(&avr->irq_pool, 0, 2, names);
    avr_irq_register_notify(mpu_irq + TWI_IRQ_OUTPUT, mpu_hook, NULL);
    avr_connect_irq(mpu_irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), mpu_irq + TWI_IRQ_OUTPUT);
    regs[0x75] = 0x68; /* WHO_AM_I */
    regs[0x6B] = 0x40; /* PWR_MGMT_1: asleep until the firmware wakes it */
}

/* ---- the UART on a pty ------------------------------------------------------------------- */

static int xon = 1;

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
    uint8_t b = (uint8_t)value;
    (void)irq;
    (void)param;
    if (write(master, &b, 1) < 0) {
        /* nobody has the port open (EIO) or the reader is behind: a UART's byte is gone */
    }
}

static void uart_xon(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)value;
    (void)param;
    xon = 1;
}

static void uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)value;
    (void)param;
    xon = 0;
}

static void attach_uart(const char *link) {
    int slave;
    uint32_t flags = 0;
    struct termios tio;
    if (openpty(&master, &slave, NULL, NULL, NULL) != 0) {
        perror("openpty");
        exit(1);
    }
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    tcgetattr(master, &tio);
    cfmakeraw(&tio);
    tcsetattr(master, TCSANOW, &tio);
    unlink(link);
    if (symlink(ttyname(slave), link) != 0) {
        perror("symlink");
        exit(1);
    }
    close(slave);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), uart_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff, NULL);
}

static void uart_in(void) {
    uint8_t b;
    while (xon && read(master, &b, 1) == 1) {
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
    }
}

/* ---- the EEPROM in a file ---------------------------------------------------------------- */

static void eeprom_load(void) {
    uint8_t ee[EE_SIZE];
    avr_eeprom_desc_t d;
    FILE *f = fopen(ee_path, "rb");
    memset(ee, 0xFF, sizeof ee); /* an erased EEPROM */
    if (f) {
        if (fread(ee, 1, sizeof ee, f) == 0) {
            /* an empty file: erased */
        }
        fclose(f);
    }
    d.ee = ee;
    d.offset = 0;
    d.size = EE_SIZE;
    avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
    memcpy(ee_saved, ee, sizeof ee);
}

static void eeprom_save_if_changed(void) {
    avr_eeprom_desc_t d;
    char tmp[4096];
    FILE *f;
    d.ee = NULL;
    d.offset = 0;
    d.size = EE_SIZE;
    avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (d.ee == NULL || memcmp(d.ee, ee_saved, EE_SIZE) == 0) return;
    snprintf(tmp, sizeof tmp, "%s.tmp", ee_path);
    f = fopen(tmp, "wb");
    if (!f) return;
    if (fwrite(d.ee, 1, EE_SIZE, f) == EE_SIZE && fclose(f) == 0 && rename(tmp, ee_path) == 0) {
        memcpy(ee_saved, d.ee, EE_SIZE);
    }
}

static void on_signal(int sig) {
    (void)sig;
    stop = 1;
}

int main(int argc, char **argv) {
    elf_firmware_t fw;
    int state = cpu_Running;
    uint64_t next_io = 0;
    if (argc < 4) {
        fprintf(stderr, "usage: %s SKETCH.elf EEPROM_FILE LINK [REST_S]\n", argv[0]);
        return 2;
    }
    ee_path = argv[2];
    if (argc > 4) rest_s = atof(argv[4]);
    if (!(rest_s > 0.2)) rest_s = 1.6;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) return 2;
    avr_init(avr);
    avr->log = 0;
    fw.frequency = FREQ;
    avr_load_firmware(avr, &fw);
    eeprom_load();
    attach_mpu();
    attach_uart(argv[3]);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);
    printf("%s\n", argv[3]);
    fflush(stdout);
    while (!stop && state != cpu_Done && state != cpu_Crashed) {
        state = avr_run(avr);
        if (avr->cycle >= next_io) { /* every 0.5 ms of simulated time */
            uart_in();
            next_io = avr->cycle + FREQ / 2000;
            if ((avr->cycle / (FREQ / 4)) != ((avr->cycle - FREQ / 2000) / (FREQ / 4))) {
                eeprom_save_if_changed(); /* four times a simulated second */
            }
        }
    }
    eeprom_save_if_changed();
    unlink(argv[3]);
    return state == cpu_Crashed ? 1 : 0;
}
