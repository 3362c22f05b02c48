/* ARM semihosting (QEMU -semihosting-config enable=on,target=native):
 * BKPT 0xAB with the operation in r0 and a parameter block in r1. */
#include <stdint.h>
#include "hx_io.h"

#define SYS_OPEN   0x01
#define SYS_CLOSE  0x02
#define SYS_WRITE0 0x04
#define SYS_WRITE  0x05
#define SYS_READ   0x06
#define SYS_EXIT   0x18
#define ADP_Stopped_ApplicationExit 0x20026u
#define ADP_Stopped_RunTimeErrorUnknown 0x20023u

static int32_t semi(int32_t op, const void *arg)
{
    register int32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static uint32_t slen(const char *s)
{
    uint32_t n = 0;
    while (s[n]) n++;
    return n;
}

static int open_mode(const char *name, uint32_t mode)
{
    uint32_t blk[3] = {(uint32_t)(uintptr_t)name, mode, slen(name)};
    return semi(SYS_OPEN, blk);
}

int hx_open_read(const char *name) { return open_mode(name, 1u); }    /* "rb" */
int hx_open_write(const char *name) { return open_mode(name, 5u); }   /* "wb" */

uint32_t hx_read(int h, void *buf, uint32_t len)
{
    uint32_t blk[3] = {(uint32_t)h, (uint32_t)(uintptr_t)buf, len};
    int32_t left = semi(SYS_READ, blk);      /* bytes NOT read */
    return left < 0 ? 0u : len - (uint32_t)left;
}

int hx_write(int h, const void *buf, uint32_t len)
{
    uint32_t blk[3] = {(uint32_t)h, (uint32_t)(uintptr_t)buf, len};
    return semi(SYS_WRITE, blk) == 0 ? 0 : -1;
}

void hx_close(int h)
{
    uint32_t blk[1] = {(uint32_t)h};
    (void)semi(SYS_CLOSE, blk);
}

void hx_log(const char *s) { (void)semi(SYS_WRITE0, s); }

void hx_exit(int code)
{
    /* 32-bit semihosting SYS_EXIT takes the reason itself in r1: ApplicationExit
     * makes QEMU exit 0, anything else 1. */
    (void)semi(SYS_EXIT, (const void *)(uintptr_t)(code == 0 ? ADP_Stopped_ApplicationExit
                                                            : ADP_Stopped_RunTimeErrorUnknown));
    for (;;) {
    }
}
