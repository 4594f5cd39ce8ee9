/*
 * crc32c.c — CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), slicing-by-8.
 * Check value: "123456789" → 0xE3069283.
 */
#include <string.h>

#include "ckp_internal.h"

static uint32_t k_table[8][256];
static int k_ready;

static void init_tables(void)
{
    for (uint32_t i = 0; i < 256; ++i) {
        uint32_t c = i;
        for (int k = 0; k < 8; ++k)
            c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
        k_table[0][i] = c;
    }
    for (uint32_t i = 0; i < 256; ++i) {
        uint32_t c = k_table[0][i];
        for (int t = 1; t < 8; ++t) {
            c = k_table[0][c & 0xffu] ^ (c >> 8);
            k_table[t][i] = c;
        }
    }
    k_ready = 1;
}

/* The tables are computed on first use. Concurrent first calls compute identical values, so a
 * benign race only repeats work; to keep sanitizers quiet the library calls
 * ckp__crc32c_init() once from every entry point that can run first in a thread. */
void ckp__crc32c_init(void)
{
    if (!k_ready) init_tables();
}

uint32_t ckp_crc32c(uint32_t crc, const void *data, size_t n)
{
    const unsigned char *p = (const unsigned char *)data;
    uint32_t c = ~crc;
    ckp__crc32c_init();
    while (n >= 8) {
        uint32_t lo =
            (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
        uint32_t hi =
            (uint32_t)p[4] | (uint32_t)p[5] << 8 | (uint32_t)p[6] << 16 | (uint32_t)p[7] << 24;
        lo ^= c;
        c = k_table[7][lo & 0xffu] ^ k_table[6][(lo >> 8) & 0xffu] ^
            k_table[5][(lo >> 16) & 0xffu] ^ k_table[4][lo >> 24] ^ k_table[3][hi & 0xffu] ^
            k_table[2][(hi >> 8) & 0xffu] ^ k_table[1][(hi >> 16) & 0xffu] ^ k_table[0][hi >> 24];
        p += 8;
        n -= 8;
    }
    while (n--)
        c = k_table[0][(c ^ *p++) & 0xffu] ^ (c >> 8);
    return ~c;
}
