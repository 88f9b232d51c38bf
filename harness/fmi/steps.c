/* The master loop's steps in C (railride.fmi.steps): what FmuRunner._loop does per step, for
 * a chunk of steps in one call, without a Python call per FMI call.
 *
 * Step k (k = first .. first + n - 1) sets the inputs of row k (when there are inputs), takes
 * fmi2DoStep(k h, h) and gets every output into row k - first of `rows`; the FMU's own
 * functions are called with the very arguments the Python loop gives them. Returns the steps
 * completed; on a status worse than fmi2Warning, stops there and says which call it was
 * (*failed: 1 fmi2SetReal, 2 fmi2DoStep, 3 fmi2GetReal) and its *status.
 */
#include <stddef.h>

#include "fmi2Functions.h"

__attribute__((visibility("default"))) int railride_steps(
    fmi2DoStepTYPE *do_step, fmi2GetRealTYPE *get_real, fmi2SetRealTYPE *set_real,
    fmi2Component c, long first, int n, double h, const fmi2ValueReference *refs,
    size_t n_refs, double *rows, const fmi2ValueReference *in_refs, size_t n_in,
    const double *inputs, int *failed, int *status) {
    *failed = 0;
    for (int i = 0; i < n; i++) {
        const long k = first + i;
        fmi2Status s;
        if (n_in && (s = set_real(c, in_refs, n_in, inputs + (size_t)k * n_in)) > fmi2Warning) {
            *failed = 1, *status = s;
            return i;
        }
        if ((s = do_step(c, (double)k * h, h, fmi2True)) > fmi2Warning) {
            *failed = 2, *status = s;
            return i;
        }
        if ((s = get_real(c, refs, n_refs, rows + (size_t)i * n_refs)) > fmi2Warning) {
            *failed = 3, *status = s;
            return i;
        }
    }
    return n;
}
