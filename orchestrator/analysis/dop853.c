/* The monolithic reference's integrator in C: scipy's DOP853 (scipy/integrate/_ivp/rk.py), the
 * class that solve_ivp(method="DOP853") steps, stepped here the way
 * orchestrator.analysis.reference.integrate_segment steps it, over the generated right-hand side
 * ideal_rhs of the same translation unit (reference_c.py appends this file to the generated C).
 *
 * Mirrors, line for line:
 *   OdeSolver.__init__ / RungeKutta.__init__: f = fun(t0, y0), select_initial_step (common.py);
 *   RungeKutta._step_impl: min_step, the clipped step to t_bound, rk_step, the error norm of
 *     DOP853._estimate_error_norm, SAFETY, MIN_FACTOR, MAX_FACTOR, the error exponent -1/8;
 *   DOP853._dense_output_impl and Dop853DenseOutput._call_impl for every step that holds a sample;
 *   integrate_segment: a sample on a step boundary belongs to the step that ends there.
 * The Butcher tableau is not written here: the caller passes scipy's own arrays
 * (scipy.integrate._ivp.dop853_coefficients). The sums run in index order, so the floats may
 * differ from numpy's dot products in the last bits; tests/test_reference_c.py bounds the
 * difference to scipy's stepping.
 *
 * Every right-hand-side evaluation checks the law's singularity predicates on the traced
 * arguments (quadmodel.controller.thrust_is_singular and tilt_is_singular, mirrored below as in
 * the native Controller); the first singular evaluation ends the segment, and the caller raises
 * quadmodel's own error for it. */

#define DOP_N 24            /* the loop's state */
#define DOP_STAGES 12       /* dop853_coefficients.N_STAGES */
#define DOP_EXTENDED 16     /* N_STAGES_EXTENDED */
#define DOP_POWER 7         /* INTERPOLATOR_POWER */
#define DOP_SAFETY 0.9
#define DOP_MIN_FACTOR 0.2
#define DOP_MAX_FACTOR 10.0

/* qref_dop853's return values */
#define DOP_FINISHED 0
#define DOP_TOO_SMALL_STEP 1
#define DOP_SINGULAR 2

/* the tableau as the caller packs it: A (16 x 16, row-major), C (16), E3 (13), E5 (13), D (4 x 16) */
#define TAB_A(tab, i, j) ((tab)[(i) * DOP_EXTENDED + (j)])
#define TAB_C(tab) ((tab) + DOP_EXTENDED * DOP_EXTENDED)
#define TAB_E3(tab) (TAB_C(tab) + DOP_EXTENDED)
#define TAB_E5(tab) (TAB_E3(tab) + DOP_STAGES + 1)
#define TAB_D(tab) (TAB_E5(tab) + DOP_STAGES + 1)

typedef struct {
    const double *p;
    double tilt_limit;      /* quadmodel.controller.TILT_LIMIT_COS */
    int64_t nfev;
    double *stop;           /* the singular evaluation: t, y[24], thrust, cos_phi, cos_theta */
} dop_rhs;

/* quadmodel.controller.thrust_is_singular (not x12 > 0) and tilt_is_singular */
static int dop_singular(const dop_rhs *f, double thrust, double cos_phi, double cos_theta)
{
    return !(thrust > 0.0) || cos_phi < f->tilt_limit || cos_theta < f->tilt_limit;
}

/* fun(t, y) -> dy; 1 (and f->stop filled) where the law is singular */
static int dop_eval(dop_rhs *f, double t, const double *y, double *dy)
{
    double thrust, tilt[2];
    f->nfev++;
    ideal_rhs(&t, y, f->p, dy, &thrust, tilt);
    if (dop_singular(f, thrust, tilt[0], tilt[1])) {
        f->stop[0] = t;
        for (int j = 0; j < DOP_N; j++)
            f->stop[1 + j] = y[j];
        f->stop[1 + DOP_N] = thrust;
        f->stop[2 + DOP_N] = tilt[0];
        f->stop[3 + DOP_N] = tilt[1];
        return 1;
    }
    return 0;
}

/* common.norm: the RMS norm */
static double dop_norm(const double *x)
{
    double s = 0.0;
    for (int j = 0; j < DOP_N; j++)
        s += x[j] * x[j];
    return sqrt(s) / sqrt((double)DOP_N);
}

/* common.select_initial_step with order 7 (error_estimator_order), max_step = inf, direction 1 */
static int dop_initial_step(dop_rhs *f, double t0, const double *y0, double t_bound, const double *f0,
                            double rtol, double atol, double *h_abs)
{
    double scale[DOP_N], v[DOP_N], y1[DOP_N], f1[DOP_N];
    double interval = fabs(t_bound - t0), d0, d1, d2, h0, h1, h;
    if (interval == 0.0) {
        *h_abs = 0.0;
        return 0;
    }
    for (int j = 0; j < DOP_N; j++)
        scale[j] = atol + fabs(y0[j]) * rtol;
    for (int j = 0; j < DOP_N; j++)
        v[j] = y0[j] / scale[j];
    d0 = dop_norm(v);
    for (int j = 0; j < DOP_N; j++)
        v[j] = f0[j] / scale[j];
    d1 = dop_norm(v);
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (interval < h0)
        h0 = interval;
    for (int j = 0; j < DOP_N; j++)
        y1[j] = y0[j] + h0 * 1.0 * f0[j];
    if (dop_eval(f, t0 + h0 * 1.0, y1, f1))
        return 1;
    for (int j = 0; j < DOP_N; j++)
        v[j] = (f1[j] - f0[j]) / scale[j];
    d2 = dop_norm(v) / h0;
    if (d1 <= 1e-15 && d2 <= 1e-15)
        h1 = (1e-6 > h0 * 1e-3) ? 1e-6 : h0 * 1e-3;
    else
        h1 = pow(0.01 / (d1 > d2 ? d1 : d2), 1.0 / (7 + 1));
    h = 100 * h0;
    if (h1 < h)
        h = h1;
    if (interval < h)
        h = interval;
    *h_abs = h;
    return 0;
}

/* rk.rk_step: stages 1..11 into K, y_new, f_new = fun(t + h, y_new) into K[12] */
static int dop_rk_step(dop_rhs *f, const double *tab, double t, const double *y, double h,
                       double K[][DOP_N], double *y_new)
{
    double ys[DOP_N];
    const double *c = TAB_C(tab);
    for (int s = 1; s < DOP_STAGES; s++) {
        for (int j = 0; j < DOP_N; j++) {
            double dot = 0.0;
            for (int k = 0; k < s; k++)
                dot += K[k][j] * TAB_A(tab, s, k);
            ys[j] = y[j] + dot * h;
        }
        if (dop_eval(f, t + c[s] * h, ys, K[s]))
            return 1;
    }
    for (int j = 0; j < DOP_N; j++) {
        double dot = 0.0;
        for (int k = 0; k < DOP_STAGES; k++)
            dot += K[k][j] * TAB_A(tab, DOP_STAGES, k);       /* B = A[N_STAGES, :N_STAGES] */
        y_new[j] = y[j] + h * dot;
    }
    return dop_eval(f, t + h, y_new, K[DOP_STAGES]);
}

/* DOP853._estimate_error_norm */
static double dop_error_norm(const double *tab, double K[][DOP_N], double h, const double *scale)
{
    const double *e3 = TAB_E3(tab), *e5 = TAB_E5(tab);
    double s3 = 0.0, s5 = 0.0, n3, n5, denom;
    for (int j = 0; j < DOP_N; j++) {
        double a3 = 0.0, a5 = 0.0;
        for (int k = 0; k <= DOP_STAGES; k++) {
            a5 += K[k][j] * e5[k];
            a3 += K[k][j] * e3[k];
        }
        a5 /= scale[j];
        a3 /= scale[j];
        s5 += a5 * a5;
        s3 += a3 * a3;
    }
    n5 = sqrt(s5);
    n3 = sqrt(s3);
    n5 *= n5;
    n3 *= n3;
    if (n5 == 0.0 && n3 == 0.0)
        return 0.0;
    denom = n5 + 0.01 * n3;
    return fabs(h) * n5 / sqrt(denom * DOP_N);
}

/* DOP853._dense_output_impl (the three extra stages, F) and Dop853DenseOutput._call_impl at
 * samples[first..last) */
static int dop_dense(dop_rhs *f, const double *tab, double t_old, double t, const double *y_old,
                     const double *y, const double *f_new, double h, double K[][DOP_N], const double *samples,
                     int64_t first, int64_t last, double *states)
{
    double ys[DOP_N], F[DOP_POWER][DOP_N];
    const double *c = TAB_C(tab), *D = TAB_D(tab);
    for (int s = DOP_STAGES + 1; s < DOP_EXTENDED; s++) {
        for (int j = 0; j < DOP_N; j++) {
            double dot = 0.0;
            for (int k = 0; k < s; k++)
                dot += K[k][j] * TAB_A(tab, s, k);
            ys[j] = y_old[j] + dot * h;
        }
        if (dop_eval(f, t_old + c[s] * h, ys, K[s]))
            return 1;
    }
    for (int j = 0; j < DOP_N; j++) {
        double delta = y[j] - y_old[j];
        F[0][j] = delta;
        F[1][j] = h * K[0][j] - delta;
        F[2][j] = 2 * delta - h * (f_new[j] + K[0][j]);
        for (int r = 0; r < DOP_POWER - 3; r++) {
            double dot = 0.0;
            for (int k = 0; k < DOP_EXTENDED; k++)
                dot += D[r * DOP_EXTENDED + k] * K[k][j];
            F[3 + r][j] = h * dot;
        }
    }
    for (int64_t i = first; i < last; i++) {
        double x = (samples[i] - t_old) / (t - t_old), *out = states + i * DOP_N;
        for (int j = 0; j < DOP_N; j++) {
            double v = 0.0;
            for (int r = 0; r < DOP_POWER; r++) {
                v += F[DOP_POWER - 1 - r][j];
                if (r % 2 == 0)
                    v *= x;
                else
                    v *= 1 - x;
            }
            out[j] = v + y_old[j];
        }
    }
    return 0;
}

/* the first index in samples[0..m) whose time is > t (numpy.searchsorted(side="right")) */
static int64_t dop_after(const double *samples, int64_t m, double t)
{
    int64_t lo = 0, hi = m;
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (t < samples[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

/* reference.integrate_segment in C: from t0 to t1 (> t0), the states at the m samples into
 * states (m x 24), the solver's state at t1 into y1; counts[0] the samples written, counts[1] the
 * right-hand-side evaluations; on DOP_TOO_SMALL_STEP stop[0] is the time reached, on DOP_SINGULAR
 * stop holds the singular evaluation. */
int64_t qref_dop853(double t0, double t1, const double *y0, int64_t m, const double *samples, double rtol,
                    double atol, const double *p, const double *tab, double tilt_limit, double *y1, double *states,
                    int64_t *counts, double *stop)
{
    double K[DOP_EXTENDED][DOP_N], y[DOP_N], y_new[DOP_N], fy[DOP_N], scale[DOP_N];
    double t = t0, h_abs;
    int64_t i = 0;
    dop_rhs f = {p, tilt_limit, 0, stop};
    int status = DOP_FINISHED;
    for (int j = 0; j < DOP_N; j++)
        y[j] = y0[j];
    if (dop_eval(&f, t, y, fy) || dop_initial_step(&f, t, y, t1, fy, rtol, atol, &h_abs)) {
        status = DOP_SINGULAR;
        goto done;
    }
    if (t == t1) {          /* OdeSolver.step's corner: no step, a constant dense output */
        for (; i < m; i++)
            for (int j = 0; j < DOP_N; j++)
                states[i * DOP_N + j] = y[j];
    }
    while (t != t1) {
        double min_step = 10 * fabs(nextafter(t, INFINITY) - t), h = 0.0, t_new = t;
        int accepted = 0, rejected = 0, finished;
        int64_t last;
        if (h_abs < min_step)
            h_abs = min_step;
        while (!accepted) {
            double error_norm, factor;
            if (h_abs < min_step) {
                status = DOP_TOO_SMALL_STEP;
                stop[0] = t;
                goto done;
            }
            h = h_abs * 1.0;
            t_new = t + h;
            if (1.0 * (t_new - t1) > 0)
                t_new = t1;
            h = t_new - t;
            h_abs = fabs(h);
            for (int j = 0; j < DOP_N; j++)
                K[0][j] = fy[j];
            if (dop_rk_step(&f, tab, t, y, h, K, y_new)) {
                status = DOP_SINGULAR;
                goto done;
            }
            for (int j = 0; j < DOP_N; j++) {
                double a = fabs(y[j]), b = fabs(y_new[j]);
                scale[j] = atol + (a > b ? a : b) * rtol;    /* np.maximum: b where a is NaN too */
                if (a != a)
                    scale[j] = atol + a * rtol;
            }
            error_norm = dop_error_norm(tab, K, h, scale);
            if (error_norm < 1) {
                if (error_norm == 0)
                    factor = DOP_MAX_FACTOR;
                else {
                    factor = DOP_SAFETY * pow(error_norm, -1.0 / (7 + 1));
                    if (factor > DOP_MAX_FACTOR)
                        factor = DOP_MAX_FACTOR;
                }
                if (rejected && factor > 1)
                    factor = 1;
                h_abs *= factor;
                accepted = 1;
            } else {
                factor = DOP_SAFETY * pow(error_norm, -1.0 / (7 + 1));
                h_abs *= factor > DOP_MIN_FACTOR ? factor : DOP_MIN_FACTOR;
                rejected = 1;
            }
        }
        finished = (t_new - t1) >= 0;
        last = finished ? m : dop_after(samples, m, t_new);
        if (last > i) {
            if (dop_dense(&f, tab, t, t_new, y, y_new, K[DOP_STAGES], h, K, samples, i, last, states)) {
                status = DOP_SINGULAR;
                goto done;
            }
            i = last;
        }
        t = t_new;
        for (int j = 0; j < DOP_N; j++) {
            y[j] = y_new[j];
            fy[j] = K[DOP_STAGES][j];
        }
        if (finished)
            break;
    }
done:
    for (int j = 0; j < DOP_N; j++)
        y1[j] = y[j];
    counts[0] = i;
    counts[1] = f.nfev;
    return status;
}
