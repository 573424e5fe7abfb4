/* Energy's kernel (exolog/analysis/energy.py): the play operator. */
#include "exolog_native.h"

/* _play_kernel: the output moves only when x leaves +-half_width around it. */
EXO_API void exo_play(const double *x, int64_t n, double half_width, double *y) {
    double cur = n > 0 ? x[0] : 0.0;
    for (int64_t k = 0; k < n; ++k) {
        const double v = x[k];
        if (v > cur + half_width)
            cur = v - half_width;
        else if (v < cur - half_width)
            cur = v + half_width;
        y[k] = cur;
    }
}
