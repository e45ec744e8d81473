#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static double uniform(unsigned *s)
{
    *s = *s * 1103515245u + 12345u;
    return ((*s >> 8) + 0.5) / 16777216.0;
}

double tu_gauss(unsigned *s)
{
    double u = uniform(s), v = uniform(s);
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

static char *join(const char *dir, const char *name)
{
    size_t n = strlen(dir) + strlen(name) + 2;
    char *p = malloc(n);
    snprintf(p, n, "%s/%s", dir, name);
    return p;
}

void tu_write_file(const char *dir, const char *name, const char *content)
{
    char *p = join(dir, name);
    FILE *f = fopen(p, "w");
    if (!f) {
        perror(p);
        abort();
    }
    fputs(content, f);
    fclose(f);
    free(p);
}

char *tu_read_file(const char *dir, const char *name, size_t *len)
{
    char *p = join(dir, name);
    FILE *f = fopen(p, "rb");
    if (!f) {
        perror(p);
        abort();
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (fread(buf, 1, (size_t)n, f) != (size_t)n)
        abort();
    buf[n] = '\0';
    fclose(f);
    free(p);
    if (len)
        *len = (size_t)n;
    return buf;
}

void tu_replace_in_file(const char *dir, const char *name, const char *from,
                        const char *to)
{
    char *s = tu_read_file(dir, name, NULL);
    char *at = strstr(s, from);
    if (!at) {
        fprintf(stderr, "tu_replace_in_file: '%s' not in %s\n", from, name);
        abort();
    }
    size_t n = strlen(s) - strlen(from) + strlen(to) + 1;
    char *out = malloc(n);
    snprintf(out, n, "%.*s%s%s", (int)(at - s), s, to, at + strlen(from));
    tu_write_file(dir, name, out);
    free(s);
    free(out);
}

void tu_remove_dir(char *dir)
{
    char cmd[4200];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", dir);
    free(dir);
}

char *tu_make_character(int n_poses, unsigned seed)
{
    char tmpl[] = "/tmp/sf-test-XXXXXX";
    if (!mkdtemp(tmpl))
        abort();
    char *dir = strdup(tmpl);
    char *poses = join(dir, "poses");
    if (mkdir(poses, 0700) != 0)
        abort();
    free(poses);

    tu_write_file(dir, "features.tsv",
                  "id\tname\tgroup\tvertex\tsketchable\tboundary\n"
                  "4.6\tbrow_outer\tbrow_r\t30\t1\t1\n"
                  "4.4\tbrow_mid\tbrow_r\t31\t1\t0\n"
                  "4.2\tbrow_inner\tbrow_r\t32\t1\t1\n"
                  "3.8\teye_outer\teye_r\t13\t1\t1\n"
                  "3.2\teye_upper\teye_r\t19\t1\t0\n"
                  "3.12\teye_inner\teye_r\t20\t1\t1\n"
                  "3.4\teye_lower\teye_r\t14\t1\t0\n"
                  "9.3\tnose_tip\tnose\t2\t0\t0\n"
                  "9.15\tnose_bridge\tnose\t3\t0\t0\n");

    enum { N = TU_GRID * TU_GRID, MODES = 3 };
    double mode[MODES][N][3];
    for (int m = 0; m < MODES; m++)
        for (int v = 0; v < N; v++)
            for (int j = 0; j < 3; j++)
                mode[m][v][j] = 0.3 * sin((m + 1) * 0.7 * (v % TU_GRID) + j) *
                                cos((m + 2) * 0.5 * (v / TU_GRID) - j);
    char line[256];
    size_t cap = 1 << 16;
    char *table = malloc(cap);
    snprintf(table, cap, "index\tname\tfile\tblendshape_weights\n");
    for (int p = 0; p < n_poses; p++) {
        double w[MODES] = {0};
        for (int m = 0; p > 0 && m < MODES; m++)
            w[m] = tu_gauss(&seed);
        char name[64], *obj = malloc(cap);
        snprintf(name, sizeof name, "poses/%02d.obj", p);
        snprintf(obj, cap, "# synthetic pose %d\n", p);
        for (int v = 0; v < N; v++) {
            double x[3] = {v % TU_GRID, v / TU_GRID, 0.0};
            for (int m = 0; m < MODES; m++)
                for (int j = 0; j < 3; j++)
                    x[j] += w[m] * mode[m][v][j];
            snprintf(line, sizeof line, "v %.6f %.6f %.6f\n", x[0], x[1], x[2]);
            strncat(obj, line, cap - strlen(obj) - 1);
        }
        for (int r = 0; r + 1 < TU_GRID; r++)
            for (int c = 0; c + 1 < TU_GRID; c++) {
                int a = r * TU_GRID + c + 1; /* OBJ is 1-based */
                snprintf(line, sizeof line, "f %d %d %d %d\n", a, a + 1,
                         a + 1 + TU_GRID, a + TU_GRID);
                strncat(obj, line, cap - strlen(obj) - 1);
            }
        tu_write_file(dir, name, obj);
        free(obj);
        snprintf(line, sizeof line, "%d\tpose_%d\t%s\t\n", p, p, name);
        strncat(table, line, cap - strlen(table) - 1);
    }
    tu_write_file(dir, "poses.tsv", table);
    free(table);
    return dir;
}
