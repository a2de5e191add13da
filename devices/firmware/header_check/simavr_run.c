/*
 * simavr_run.c - run an AVR ELF on simavr's cycle-counting ATmega328P and print what it reports.
 *
 * Usage: simavr_run FIRMWARE.elf [MCU] [FREQ_HZ]   (default atmega328p, 16000000)
 * The firmware reports through two general-purpose I/O registers (no UART timing involved):
 *   GPIOR0 (data address 0x3E)  a data byte      -> "B <byte>"
 *   GPIOR1 (data address 0x4A)  a marker value   -> "M <value> <cycle>"
 * The run ends when the firmware sleeps with interrupts off (simavr's cpu_Done) or crashes;
 * the last line is "END done <cycle>" or "END crashed <cycle>"; exit status 0 only for done.
 * Build: cc -I/usr/include/simavr simavr_run.c -lsimavr   (Debian: libsimavr-dev)
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"

#define ADDR_GPIOR0 0x3E
#define ADDR_GPIOR1 0x4A
#define MAX_CYCLES 4000000000ULL

static void on_data(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)avr;
    (void)addr;
    (void)param;
    printf("B %u\n", v);
}

static void on_marker(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr;
    (void)param;
    printf("M %u %llu\n", v, (unsigned long long)avr->cycle);
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    const char *mcu = argc > 2 ? argv[2] : "atmega328p";
    unsigned long freq = argc > 3 ? strtoul(argv[3], NULL, 10) : 16000000UL;
    avr_t *avr;
    int state;
    memset(&fw, 0, sizeof fw);
    if (argc < 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf [MCU] [FREQ_HZ]\n", argv[0]);
        return 2;
    }
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name(mcu);
    if (avr == NULL) {
        fprintf(stderr, "simavr has no MCU %s\n", mcu);
        return 2;
    }
    avr_init(avr);
    avr->log = 0;
    fw.frequency = (uint32_t)freq;
    avr_load_firmware(avr, &fw);
    avr_register_io_write(avr, ADDR_GPIOR0, on_data, NULL);
    avr_register_io_write(avr, ADDR_GPIOR1, on_marker, NULL);
    do {
        state = avr_run(avr);
    } while (state != cpu_Done && state != cpu_Crashed && avr->cycle < MAX_CYCLES);
    printf("END %s %llu\n", state == cpu_Done ? "done" : "crashed", (unsigned long long)avr->cycle);
    return state == cpu_Done ? 0 : 1;
}
