/* em_tool: runs our EM (or PPCA fit) on data from stdin and prints the
 * result, so an independent implementation (scikit-learn, in
 * crosscheck_sklearn.py) can be compared with it.
 *   em_tool gmm:  stdin "n d k", n×d data, k weights, k×d means, k×d×d covs
 *                 stdout ll, weights, means, covs (EM with reg_covar 1e-6)
 *   em_tool ppca: stdin "n d q", n×d data
 *                 stdout sigma2, mean log-likelihood per sample, and the
 *                 model covariance WWᵀ + σ²I (d×d) */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gmm.h"
#include "ppca.h"

static double *read_doubles(size_t n)
{
    double *v = malloc(sizeof *v * (n ? n : 1));
    for (size_t i = 0; i < n; i++)
        if (scanf("%lf", &v[i]) != 1) {
            fprintf(stderr, "em_tool: short input\n");
            exit(2);
        }
    return v;
}

int main(int argc, char **argv)
{
    int n, d, k;
    if (argc != 2 || scanf("%d %d %d", &n, &d, &k) != 3 || n < 1 || d < 1 || k < 1) {
        fprintf(stderr, "usage: em_tool gmm|ppca < input\n");
        return 2;
    }
    double *X = read_doubles((size_t)n * d);
    sf_error err = {0};
    if (strcmp(argv[1], "ppca") == 0) {
        sf_ppca p;
        if (sf_ppca_alloc(&p, d, k, &err) != SF_OK ||
            sf_ppca_fit(&p, X, n, NULL, (sf_var_floor){0, 0}, &err) != SF_OK) {
            fprintf(stderr, "em_tool: %s\n", err.message);
            return 1;
        }
        double ll = 0;
        for (int i = 0; i < n; i++)
            ll += sf_ppca_log_density(&p, X + (size_t)i * d);
        printf("%.17g\n%.17g\n", p.sigma2, ll / n);
        for (int a = 0; a < d; a++)
            for (int b = 0; b < d; b++) {
                double c = a == b ? p.sigma2 : 0.0;
                for (int j = 0; j < k; j++)
                    c += p.W[(size_t)a * k + j] * p.W[(size_t)b * k + j];
                printf("%.17g ", c);
            }
        printf("\n");
        sf_ppca_free(&p);
        free(X);
        return 0;
    }
    sf_gmm g;
    sf_gmm_alloc(&g, k, d, NULL);
    double *w = read_doubles(k), *mu = read_doubles((size_t)k * d),
           *cv = read_doubles((size_t)k * d * d);
    memcpy(g.weights, w, sizeof(double) * k);
    memcpy(g.means, mu, sizeof(double) * k * d);
    memcpy(g.covs, cv, sizeof(double) * k * d * d);
    double ll;
    int it;
    sf_em_opts o = {.max_iter = 2000, .tol = 1e-13, .reg_covar = 1e-6};
    if (sf_gmm_prepare(&g, &err) != SF_OK ||
        sf_gmm_fit_em(&g, X, n, &o, &ll, &it, &err) != SF_OK) {
        fprintf(stderr, "em_tool: %s\n", err.message);
        return 1;
    }
    printf("%.17g\n", ll / n);
    for (int i = 0; i < k; i++)
        printf("%.17g ", g.weights[i]);
    printf("\n");
    for (int i = 0; i < k * d; i++)
        printf("%.17g ", g.means[i]);
    printf("\n");
    for (int i = 0; i < k * d * d; i++)
        printf("%.17g ", g.covs[i]);
    printf("\n");
    free(w), free(mu), free(cv), free(X);
    sf_gmm_free(&g);
    return 0;
}
