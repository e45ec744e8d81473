/* The character loader (server/model/character.c, tsv.c and the OpenMesh
 * OBJ shim) on a folder written from the input. The input is a small
 * archive of named files:
 *     --- poses.tsv
 *     index\tname\tfile\tblendshape_weights
 *     ...
 *     --- poses/00.obj
 *     v 0 0 0
 *     ...
 * (contours.tsv, the optional feature curves, too: the "contours" seed).
 * Names are checked here (letters, digits, '_', '.', one "poses/" prefix),
 * so the input can't write outside its folder; a loaded character is
 * checked again by copying its topology. */
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "character.h"
#include "fuzz_common.h"

#define MAX_FILES 16

static char folder[160];

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    fuzz_init();
    snprintf(folder, sizeof folder, "%s/char", fuzz_temp_dir());
    return 0;
}

static int name_ok(const char *s, size_t n)
{
    if (n >= 7 && memcmp(s, "poses/", 6) == 0)
        s += 6, n -= 6;
    if (n == 0 || n > 48 || s[0] == '.')
        return 0;
    for (size_t i = 0; i < n; i++)
        if (!(s[i] == '_' || s[i] == '.' || s[i] == '-' || (s[i] >= '0' && s[i] <= '9') ||
              (s[i] >= 'a' && s[i] <= 'z') || (s[i] >= 'A' && s[i] <= 'Z')))
            return 0;
    return 1;
}

static void clear_folder(void)
{
    char path[512];
    const char *subs[] = {"poses", ""};
    for (int k = 0; k < 2; k++) {
        char dir[200];
        snprintf(dir, sizeof dir, "%s/%s", folder, subs[k]);
        DIR *d = opendir(dir);
        for (struct dirent *de; d && (de = readdir(d));) {
            if (de->d_name[0] == '.' || strcmp(de->d_name, "poses") == 0)
                continue;
            snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
            unlink(path);
        }
        if (d)
            closedir(d);
    }
}

/* The newline before the next "--- " line at or after from, or NULL. */
static const char *find_mark(const char *from, const char *end)
{
    for (const char *q = from; q + 5 <= end; q++)
        if (q[0] == '\n' && memcmp(q + 1, "--- ", 4) == 0)
            return q;
    return NULL;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mkdir(folder, 0700);
    char poses[200];
    snprintf(poses, sizeof poses, "%s/poses", folder);
    mkdir(poses, 0700);
    clear_folder();
    const char *p = (const char *)data, *end = p + size;
    int files = 0;
    /* Text before the first "--- " line is ignored. */
    const char *mark = size >= 4 && memcmp(p, "--- ", 4) == 0 ? p : NULL;
    if (!mark && (mark = find_mark(p, end)))
        mark++;
    while (mark && files < MAX_FILES) {
        const char *name = mark + 4;
        const char *eol = memchr(name, '\n', (size_t)(end - name));
        if (!eol)
            break;
        /* The file runs to the newline before the next mark, inclusive. */
        const char *nl = find_mark(eol, end);
        const char *body = eol + 1, *stop = nl ? nl + 1 : end;
        if (stop < body)
            stop = body;
        if (name_ok(name, (size_t)(eol - name))) {
            char path[300];
            snprintf(path, sizeof path, "%s/%.*s", folder, (int)(eol - name), name);
            FILE *f = fopen(path, "wb");
            if (f) {
                fwrite(body, 1, (size_t)(stop - body), f);
                fclose(f);
                files++;
            }
        }
        mark = nl ? nl + 1 : NULL;
    }
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(folder, &c, &err) == SF_OK) {
        sf_character copy;
        if (sf_character_copy_topology(&c, &copy, &err) == SF_OK)
            sf_character_free(&copy);
        sf_character_free(&c);
    } else if (!err.message[0]) {
        fprintf(stderr, "fuzz_character: a refusal without a message\n");
        abort();
    }
    return 0;
}
