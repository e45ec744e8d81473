/* features.tsv and contours.tsv written back from a character, in the form
 * the folder loader reads (characters/README.md): what an upload's FPs came
 * to, to download and keep beside the artist's files. */
#include "character_tables.h"

int sf_character_write_features(const sf_character *c, FILE *f)
{
    fputs("id\tname\tgroup\tvertex\tsketchable\tboundary\n", f);
    for (int i = 0; i < c->n_features; i++) {
        const sf_feature *ft = &c->features[i];
        fprintf(f, "%s\t%s\t%s\t%d\t%d\t%d\n", ft->id, ft->name, c->groups[ft->group].name,
                ft->vertex, ft->sketchable ? 1 : 0, ft->boundary ? 1 : 0);
    }
    return ferror(f) ? -1 : 0;
}

int sf_character_write_contours(const sf_character *c, FILE *f)
{
    fputs("group\tclosed\tvertices\n", f);
    for (int g = 0; g < c->n_groups; g++) {
        const sf_feature_group *gr = &c->groups[g];
        if (!gr->contour || gr->contour_n < 2)
            continue;
        fprintf(f, "%s\t%d\t", gr->name, gr->closed ? 1 : 0);
        for (int i = 0; i < gr->contour_n; i++)
            fprintf(f, i ? " %d" : "%d", gr->contour[i]);
        fputc('\n', f);
    }
    return ferror(f) ? -1 : 0;
}
