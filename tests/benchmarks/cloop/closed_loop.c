/* A plain C loop of the paper's closed loop: the reference the sweep's wall time is measured against
 * (issue 12 §3). The same arithmetic as fdtde's compiled loop (fdtde/sim/loop.py with the FTC,
 * the implicit SOED, the fused psi3, eq. (6) by RK4 with the leak of eq. (3)-(4)), operation for
 * operation, so that test_sweep_vs_c.py can check it gives the same samples before timing it.
 * Runs are spread over OpenMP threads (OMP_NUM_THREADS); each writes the same 13 signals and the
 * controller state per sample as fdtde does.
 *
 * Build: gcc -O2 -ffp-contract=off -fopenmp -shared -fPIC closed_loop.c -o libcloop.so -lm
 */
#include <math.h>
#ifdef _OPENMP
#include <omp.h>
#endif

/* threads for the next closed_loop call (1: a plain single-core loop) */
void set_threads(int k) {
#ifdef _OPENMP
    omp_set_num_threads(k);
#else
    (void)k;
#endif
}

enum { P_GA, P_GB, P_HA, P_HB, P_HC, P_HD, P_KF, P_FC, P_FEXT, P_QLI, P_PS, P_UMAX, P_OVL, NP };
enum { S_L, S_K1, S_K2, S_K3, S_TC, NS };
enum { G_K0, G_K1, G_K2, G_KS, G_GAMMA, G_EPS, G_EPSD, G_ETA0, G_TDE, G_ADAPT, G_LPF, NG };
enum { NSIG = 13, NCS = 4 };

static inline double ssqrt(double a) { return a >= 0.0 ? sqrt(a) : -sqrt(-a); }
static inline double sgn(double a) { return a > 0.0 ? 1.0 : (a < 0.0 ? -1.0 : 0.0); }

static inline double effective(double u, const double *p) {
    double o = p[P_OVL];
    if (o <= 0.0) return u;
    if (u > o) return u - o;
    if (u < -o) return u + o;
    return 0.0;
}

static inline double hydraulic(double x3, double ct, const double *p) { return p[P_HD] * (p[P_QLI] - ct * ssqrt(x3)); }
static inline double mismatched(double x2, const double *p) { return -p[P_KF] * x2 - p[P_FC] * tanh(x2) - p[P_FEXT]; }

static inline void rhs(double x1, double x2, double x3, double u, double ct, const double *p, double *d) {
    (void)x1;
    double d1 = mismatched(x2, p);
    double dx2 = p[P_GA] * x3 - p[P_GB] * x2 + d1;
    double ue = effective(u, p);
    double valve = p[P_HA] * ue * ssqrt(p[P_PS] - sgn(ue) * x3);
    d[0] = x2;
    d[1] = dx2;
    d[2] = -p[P_HB] * x3 - p[P_HC] * x2 + valve + hydraulic(x3, ct, p);
}

static inline void rk4(double *x, double u, double ct, double h, const double *p) {
    double a[3], b[3], c[3], e[3];
    rhs(x[0], x[1], x[2], u, ct, p, a);
    rhs(x[0] + 0.5 * h * a[0], x[1] + 0.5 * h * a[1], x[2] + 0.5 * h * a[2], u, ct, p, b);
    rhs(x[0] + 0.5 * h * b[0], x[1] + 0.5 * h * b[1], x[2] + 0.5 * h * b[2], u, ct, p, c);
    rhs(x[0] + h * c[0], x[1] + h * c[1], x[2] + h * c[2], u, ct, p, e);
    double s = h / 6.0;
    x[0] = x[0] + s * (a[0] + 2 * b[0] + 2 * c[0] + e[0]);
    x[1] = x[1] + s * (a[1] + 2 * b[1] + 2 * c[1] + e[1]);
    x[2] = x[2] + s * (a[2] + 2 * b[2] + 2 * c[2] + e[2]) + h * 0.0;
}

static inline double lumped(double x2, double x3, double ct, const double *p) {
    double d1 = mismatched(x2, p);
    double dx2 = p[P_GA] * x3 - p[P_GB] * x2 + d1;
    double th = tanh(x2);
    double dd1 = -(p[P_KF] + p[P_FC] * (1.0 - th * th)) * dx2;
    return dd1 - p[P_GB] * d1 + p[P_GA] * hydraulic(x3, ct, p);
}

static inline double leak(double t, double onset, double alpha, double ct0) {
    if (t < onset || ct0 == 0.0) return 0.0;
    return -expm1(-alpha * (t - onset)) * ct0;
}

static inline double drift(double x2, double x3, const double *p) {
    double ga = p[P_GA], gb = p[P_GB];
    return -gb * (ga * x3 - gb * x2) - ga * (p[P_HB] * x3 + p[P_HC] * x2);
}

static inline double input_gain(double x3, double us, const double *p) {
    double a = p[P_PS] - x3 * us;
    double floor_ = 0.01 * p[P_PS];
    return p[P_GA] * (p[P_HA] * sqrt(a > floor_ ? a : floor_));
}

static inline double virtual_input(double x2, double x3, double u, const double *p) {
    double ue = effective(u, p);
    double us = ue > 0.0 ? 1.0 : (ue < 0.0 ? -1.0 : 0.0);
    return drift(x2, x3, p) + input_gain(x3, us, p) * ue;
}

static inline double invert(double v, double x2, double x3, const double *p) {
    double num = v - drift(x2, x3, p);
    double us = num > 0.0 ? 1.0 : (num < 0.0 ? -1.0 : 0.0);
    double u = num / input_gain(x3, us, p);
    if (p[P_OVL] > 0.0) u += us * p[P_OVL];
    return u;
}

static inline double cubic_root(double rho, double k1, double k2, double k3) {
    double xi = pow(rho, 1.0 / 3.0);
    for (int i = 0; i < 60; i++) {
        double g = ((xi + k1) * xi + k2) * xi + k3 - rho;
        double dg = (3.0 * xi + 2.0 * k1) * xi + k2;
        double step = g / dg;
        xi -= step;
        if (step <= 1e-13 * xi) break;
    }
    return xi > 0.0 ? xi : 0.0;
}

/* the implicit SOED: z[0..2] updated; returns psi1..3 */
static inline void soed(double *z, double f, double tau, const double *st, double *psi) {
    double L = st[S_L], k1 = st[S_K1], k2 = st[S_K2], k3 = st[S_K3];
    double z0 = z[0], z1 = z[1], z2 = z[2], g0, g1, g2;
    double r = z0 + tau * z1 + tau * tau * z2 - f;
    double t3l = tau * tau * tau * L;
    double rho = fabs(r) / t3l;
    if (rho <= k3) {
        g0 = 0.0;
        g1 = 0.0;
        g2 = -r / (tau * tau * tau);
    } else {
        double xi = cubic_root(rho, k1, k2, k3);
        double sg = r > 0.0 ? 1.0 : -1.0;
        g0 = -sg * k1 * tau * tau * L * xi * xi;
        g1 = -sg * k2 * tau * L * xi;
        g2 = -sg * k3 * L;
    }
    z2 = z2 + tau * g2;
    z1 = z1 + tau * (z2 + g1);
    z0 = z0 + tau * (z1 + g0);
    z[0] = z0;
    z[1] = z1;
    z[2] = z2;
    psi[0] = z0;
    psi[1] = z1 + 0.5 * tau * z2;
    psi[2] = z2;
}

/* n runs of T samples. plant, model: (n, NP); fault: (n, 3) onset, alpha, ct0; ref: (T, 4);
 * noise: (n, T, 2); out: (n, NSIG, T); cs_out: (n, NCS, T). */
void closed_loop(int n, int T, const double *plant, const double *model, const double *fault,
                 const double *ref, const double *noise, double quantum, double tau, int substeps,
                 const double *st, const double *g, double *out, double *cs_out) {
    double h = tau / substeps;
#pragma omp parallel for schedule(dynamic)
    for (int i = 0; i < n; i++) {
        const double *p = plant + (long)i * NP, *m = model + (long)i * NP;
        double onset = fault[3 * i], alpha = fault[3 * i + 1], ct0 = fault[3 * i + 2];
        double x[3] = {ref[0], 0.0, p[P_FEXT] / p[P_GA]};
        double z[3] = {0, 0, 0}, prev_psi2 = 0, prev_pl = 0, prev_psi3 = 0, d1 = 0;
        int started = 0;
        double cint = 0.0, eta = g[G_ETA0], cs_s = 0.0, cdf = 0.0, u = 0.0;
        double *o = out + (long)i * NSIG * T, *co = cs_out + (long)i * NCS * T;
        for (int k = 0; k < T; k++) {
            double t = k * tau;
            double y = quantum <= 0.0 ? x[0] : nearbyint(x[0] / quantum) * quantum;
            double p1 = 0.5 * (p[P_PS] + x[2]), p2 = 0.5 * (p[P_PS] - x[2]);
            p1 += noise[((long)i * T + k) * 2];
            p2 += noise[((long)i * T + k) * 2 + 1];
            double pl = p1 - p2, psi[3], dhat;
            /* residual_step: SOED, fused psi3, TDE */
            if (!started) {
                z[0] = y; z[1] = 0.0; z[2] = 0.0;
                psi[0] = y; psi[1] = 0.0; psi[2] = 0.0;
            } else {
                soed(z, y, tau, st, psi);
            }
            double a = m[P_GA] * pl - m[P_GB] * psi[1];
            if (started) {
                double beta = tau / (st[S_TC] + tau);
                d1 += beta * (psi[2] - a - d1);
            }
            psi[2] = a + d1;
            if (!started) {
                dhat = 0.0;
                started = 1;
            } else {
                dhat = (psi[2] - prev_psi3) / tau - virtual_input(prev_psi2, prev_pl, u, m);
            }
            prev_psi2 = psi[1];
            prev_pl = pl;
            prev_psi3 = psi[2];
            /* the FTC */
            const double *r = ref + 4 * k;
            double e1 = r[0] - psi[0], e2 = r[1] - psi[1], e3 = r[2] - psi[2];
            double integral = cint + e1 * tau;
            double s = g[G_K0] * integral + g[G_K1] * e1 + g[G_K2] * e2 + e3;
            if (g[G_ADAPT] != 0.0 && fabs(s) > g[G_EPSD]) eta += tau * fabs(s) / g[G_GAMMA];
            double sat = s / g[G_EPS];
            if (sat > 1.0) sat = 1.0;
            else if (sat < -1.0) sat = -1.0;
            double dh = dhat;
            if (g[G_LPF] > 0.0) {
                dh = cdf + (1.0 - exp(-2.0 * M_PI * g[G_LPF] * tau)) * (dhat - cdf);
                cdf = dh;
            }
            double v = (r[3] + g[G_K0] * e1 + g[G_K1] * e2 + g[G_K2] * e3 + g[G_KS] * s + eta * sat
                        - g[G_TDE] * dh);
            u = invert(v, psi[1], pl, m);
            int saturated = 0;
            if (u > m[P_UMAX]) { u = m[P_UMAX]; saturated = e1 > 0.0; }
            else if (u < -m[P_UMAX]) { u = -m[P_UMAX]; saturated = e1 < 0.0; }
            if (!saturated) cint = integral;
            cs_s = s;
            double ct = leak(t, onset, alpha, ct0);
            double rec[NSIG] = {y, p1, p2, u, dhat, psi[0], psi[1], psi[2], x[0], x[1], x[2], ct,
                                lumped(x[1], x[2], ct, p)};
            for (int j = 0; j < NSIG; j++) o[(long)j * T + k] = rec[j];
            co[k] = cint; co[T + k] = eta; co[2L * T + k] = cs_s; co[3L * T + k] = cdf;
            for (int j = 0; j < substeps; j++) {
                ct = leak(t + j * h, onset, alpha, ct0);
                rk4(x, u, ct, h, p);
            }
        }
    }
}
