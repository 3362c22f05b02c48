/* Cortex-M4 entry: started by the image's own startup code (startup.c), file
 * names relative to QEMU's working directory. */
#include "hx_io.h"
int hx_main(const char *in_name, const char *out_name);
int main(void);
int main(void)
{
    hx_exit(hx_main("vectors.bin", "out_m4.bin"));
}
