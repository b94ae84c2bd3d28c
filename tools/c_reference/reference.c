/* The C reference's hand-written part: q̈ from the generated terms by a 4 × 4 Cholesky solve,
 * one classical RK4 step at constant torques (the core's integrate.rs scheme), and a timing
 * loop. The generated part, model_terms.c (python -m tools.c_reference.generate), is included
 * so that the compiler sees one translation unit. Built at run time by tools/c_reference/build.py
 * (cc -O3 -march=native -shared -fPIC), never into the source tree.
 */
#include <math.h>

#ifndef MODEL_TERMS
#define MODEL_TERMS "model_terms.c" /* or "model_terms_acos.c": -DMODEL_TERMS='"model_terms_acos.c"' */
#endif
#include MODEL_TERMS

/* q̈ for torques τ: Mq q̈ = bias + act τ. Returns 0, or -1 where the state is out of the model's
 * reach (a leg cannot reach its pedal, Mq not positive definite, or q̈ not finite). */
int unirider_qdd(const double *restrict p, const double *restrict q, const double *restrict qd,
                 const double *restrict tau, double *restrict qdd) {
    double mq[10], bias[4], act[12];
    unirider_terms(p, q, qd, mq, bias, act);
    /* Mq from its upper triangle; lower Cholesky factor L, L Lᵀ = Mq. */
    static const int at[4][4] = {{0, 1, 2, 3}, {1, 4, 5, 6}, {2, 5, 7, 8}, {3, 6, 8, 9}};
    double l[4][4] = {{0}};
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j <= i; j++) {
            double s = mq[at[i][j]];
            for (int k = 0; k < j; k++) s -= l[i][k] * l[j][k];
            if (i == j) {
                if (!(s > 0.0)) return -1;
                l[i][i] = sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    double y[4];
    for (int i = 0; i < 4; i++) {
        y[i] = bias[i] + act[3 * i] * tau[0] + act[3 * i + 1] * tau[1] + act[3 * i + 2] * tau[2];
    }
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < i; j++) y[i] -= l[i][j] * y[j];
        y[i] /= l[i][i];
    }
    for (int i = 3; i >= 0; i--) {
        for (int j = i + 1; j < 4; j++) y[i] -= l[j][i] * y[j];
        y[i] /= l[i][i];
    }
    for (int i = 0; i < 4; i++) {
        if (!isfinite(y[i])) return -1;
        qdd[i] = y[i];
    }
    return 0;
}

/* One RK4 step of length dt at constant τ, in place (x = [q, q̇]). Returns 0, or -1 (and leaves
 * the state unchanged) where a stage fails. */
int unirider_rk4(const double *restrict p, double *restrict q, double *restrict qd, const double *restrict tau,
                 double dt) {
    double k[4][8], s[8];
    const double h[3] = {dt / 2, dt / 2, dt};
    for (int i = 0; i < 4; i++) {
        s[i] = q[i];
        s[4 + i] = qd[i];
    }
    for (int stage = 0; stage < 4; stage++) {
        for (int i = 0; i < 4; i++) k[stage][i] = s[4 + i];
        if (unirider_qdd(p, s, s + 4, tau, k[stage] + 4)) return -1;
        if (stage < 3) {
            for (int i = 0; i < 4; i++) {
                s[i] = q[i] + h[stage] * k[stage][i];
                s[4 + i] = qd[i] + h[stage] * k[stage][4 + i];
            }
        }
    }
    for (int i = 0; i < 8; i++) {
        double step = dt / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
        if (i < 4) q[i] += step; else qd[i - 4] += step;
    }
    return 0;
}

/* The timing loop: `steps` RK4 steps of dt at constant τ, starting again from (q0, q̇0) every
 * `restart` steps (so that the state stays where the rider is). The last state goes to
 * (q, q̇). Returns the number of failed steps (0 in a valid run). */
long unirider_bench(const double *restrict p, const double *restrict q0, const double *restrict qd0,
                    const double *restrict tau, double dt, long steps, long restart, double *restrict q,
                    double *restrict qd) {
    long failed = 0;
    for (long n = 0; n < steps; n++) {
        if (n % restart == 0) {
            for (int i = 0; i < 4; i++) {
                q[i] = q0[i];
                qd[i] = qd0[i];
            }
        }
        failed += unirider_rk4(p, q, qd, tau, dt) != 0;
    }
    return failed;
}
