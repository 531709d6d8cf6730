/* format_real_dump.c - model_format_real (fmu_export/c/model_common.c) over doubles read as
 * raw 8-byte words from a file, one formatted text per line on stdout: the test compares it
 * with Python's repr (tests/test_native_build.py, and under wine for win64 in
 * tests/test_native_hosts.py).
 *   format_real_dump <file of doubles> */
#include <stdio.h>

#include "model.h"

int main(int argc, char **argv)
{
    FILE *f;
    double x;
    char text[64];
    if (argc != 2) {
        fprintf(stderr, "usage: format_real_dump <file of doubles>\n");
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (f == NULL) {
        fprintf(stderr, "format_real_dump: cannot open %s\n", argv[1]);
        return 2;
    }
    while (fread(&x, sizeof x, 1, f) == 1) {
        model_format_real(text, sizeof text, x);
        puts(text);
    }
    fclose(f);
    return 0;
}
