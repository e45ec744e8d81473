#include "model_summary.h"

#include <sys/stat.h>

void sf_model_print_summary(const sf_model *m, const char *file, FILE *out)
{
    const sf_character *c = &m->character;
    struct stat st;
    fprintf(out, "character %s\n", c->name);
    if (file && stat(file, &st) == 0)
        fprintf(out, "  model file        %s (%.2f MB)\n", file, st.st_size / 1e6);
    fprintf(out, "  mesh              %d vertices, %d faces, %d poses\n",
            c->n_vertices, c->n_faces, c->n_poses);
    fprintf(out, "  feature points    %d (%d sketchable) in %d groups:", c->n_features,
            m->n_sketchable, c->n_groups);
    for (int g = 0; g < c->n_groups; g++)
        fprintf(out, " %s(%d%s)", c->groups[g].name, c->groups[g].count,
                c->groups[g].sketchable ? (c->groups[g].closed ? ",loop" : ",chain") : "");
    fprintf(out, "\n");
    fprintf(out, "  FP pose MPPCA     K=%d q=%d, %d EM iterations, log-likelihood %.3f\n",
            m->fp_model.k, m->fp_model.q, m->fp_iterations, m->fp_log_lik);
    for (int i = 0; i < m->fp_model.k; i++)
        fprintf(out, "    component %d    pi=%.3f sigma2=%.3g rank %d\n", i,
                m->fp_model.weights[i], m->fp_model.comp[i].sigma2,
                sf_ppca_rank(&m->fp_model.comp[i]));
    fprintf(out, "  emission GMM      %d clusters in 3-D, %d EM iterations, log-likelihood %.3f\n",
            m->emission.k, m->emission_iterations, m->emission_log_lik);
    fprintf(out, "  dual PPCA         FP q=%d (rank %d, sigma2 %.3g), mesh q=%d (rank %d, sigma2 %.3g), %d mapping component(s)\n",
            m->dual.fp.q, sf_ppca_rank(&m->dual.fp), m->dual.fp.sigma2,
            m->dual.mesh.q, sf_ppca_rank(&m->dual.mesh), m->dual.mesh.sigma2,
            m->dual.map.k);
    fprintf(out, "  training time     %.3f s\n", m->train_seconds);
}
