#include <stdio.h>
int hx_main(const char *in_name, const char *out_name);
int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s VECTORS OUT\n", argv[0]);
        return 2;
    }
    return hx_main(argv[1], argv[2]);
}
