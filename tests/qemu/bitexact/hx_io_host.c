#include <stdio.h>
#include <stdlib.h>
#include "hx_io.h"

static FILE *g_files[4];

static int put(FILE *f)
{
    for (int i = 0; i < 4; i++) {
        if (!g_files[i]) {
            g_files[i] = f;
            return i;
        }
    }
    fclose(f);
    return -1;
}

int hx_open_read(const char *name)
{
    FILE *f = fopen(name, "rb");
    return f ? put(f) : -1;
}

int hx_open_write(const char *name)
{
    FILE *f = fopen(name, "wb");
    return f ? put(f) : -1;
}

uint32_t hx_read(int h, void *buf, uint32_t len) { return (uint32_t)fread(buf, 1, len, g_files[h]); }
int hx_write(int h, const void *buf, uint32_t len) { return fwrite(buf, 1, len, g_files[h]) == len ? 0 : -1; }

void hx_close(int h)
{
    fclose(g_files[h]);
    g_files[h] = NULL;
}

void hx_log(const char *s) { fputs(s, stderr); }
void hx_exit(int code) { exit(code); }
