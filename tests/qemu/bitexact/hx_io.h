/* File I/O of the bit-exactness harness: stdio on the host, ARM semihosting
 * under QEMU. Same harness.c for both. */
#ifndef HX_IO_H
#define HX_IO_H

#include <stdint.h>

int  hx_open_read(const char *name);    /* handle >= 0, or -1 */
int  hx_open_write(const char *name);
/* Returns the number of bytes read (< len only at end of file or error). */
uint32_t hx_read(int h, void *buf, uint32_t len);
int  hx_write(int h, const void *buf, uint32_t len);   /* 0 = ok */
void hx_close(int h);
void hx_log(const char *s);
void hx_exit(int code) __attribute__((noreturn));

#endif
