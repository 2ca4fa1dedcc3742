/*
 * boom_limit.c -- the plainest C of the benchmark chain: the speed limit of `simulate`.
 *
 * A fixed-base chain of n nodes, every link linear + cubic + regularised Coulomb:
 *     f_j = k_j d + c_j w + k3_j d^3 + fc_j clip(w / vs_j, -1, 1),
 * d, w the link's relative displacement and velocity; m_i a_i = f_ext_i - f_i + f_{i+1}.
 * Classical RK4 with the external force linear across each step (f_drv at the step
 * boundaries, row k = time k h), one fused loop over the links per stage (link j's force,
 * then node j-1's rates and RK4 sums), no checks, no dispatch, no energy terms; the state
 * y = [x_1..x_n, v_1..v_n] is copied to out every out_every steps (out: rows 0, 1, ..).
 * The operations are those of the product's core, in its order, so that the two agree bit
 * for bit.  Compiled by the product's toolchain (structure/native/toolchain.py).
 */
#include <stdlib.h>
#include <string.h>

void limit_run(int n, const double *mass, const double *k, const double *c, const double *k3,
               const double *fc, const double *vs, double h, long n_steps, int n_drv,
               const int *drv, const double *f_drv, long out_every, double *y, double *out)
{
    double *yt = malloc(sizeof(double) * 2 * n), *acc = malloc(sizeof(double) * 2 * n);
    double *fe0 = calloc(n, sizeof(double)), *fe1 = calloc(n, sizeof(double));
    double *fem = calloc(n, sizeof(double));
    const double h2 = 0.5 * h, h3 = h / 3.0, h6 = h / 6.0;
    long step;
    int i, j, stage;
    memcpy(out, y, sizeof(double) * 2 * n);
    for (step = 0; step < n_steps; ++step) {
        for (i = 0; i < n_drv; ++i) {
            fe0[drv[i]] = f_drv[step * n_drv + i];
            fe1[drv[i]] = f_drv[(step + 1) * n_drv + i];
            fem[drv[i]] = 0.5 * (fe0[drv[i]] + fe1[drv[i]]);
        }
        for (stage = 0; stage < 4; ++stage) {
            const double *x = stage ? yt : y, *v = x + n;
            const double *fe = stage == 0 ? fe0 : (stage == 3 ? fe1 : fem);
            const double wa = (stage == 0 || stage == 3) ? h6 : h3, wn = stage < 2 ? h2 : h;
            double f_in = 0.0, xin = 0.0, vin = 0.0;   /* link j-1's force, node j-1's state */
            for (j = 0; j <= n; ++j) {
                double f_out = 0.0;
                if (j < n) {   /* link j joins node j-1 (or the base) to node j */
                    const double d = x[j] - xin, w = v[j] - vin;
                    double r = w / vs[j];
                    r = r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
                    f_out = k[j] * d + c[j] * w + k3[j] * (d * d * d) + fc[j] * r;
                    xin = x[j];
                    vin = v[j];
                }
                if (j > 0) {   /* node i = j-1 between links i and i+1 */
                    const int q = j - 1;
                    const double kx = x[n + q];
                    double a = fe[q] - f_in;
                    if (j < n) a += f_out;
                    a /= mass[q];
                    if (stage == 0) {
                        acc[q] = y[q] + wa * kx;
                        acc[n + q] = y[n + q] + wa * a;
                    } else {
                        acc[q] += wa * kx;
                        acc[n + q] += wa * a;
                    }
                    if (stage < 3) {
                        yt[q] = y[q] + wn * kx;
                        yt[n + q] = y[n + q] + wn * a;
                    }
                }
                f_in = f_out;
            }
        }
        memcpy(y, acc, sizeof(double) * 2 * n);
        if ((step + 1) % out_every == 0)
            memcpy(out + (size_t)((step + 1) / out_every) * 2 * n, y, sizeof(double) * 2 * n);
    }
    free(yt);
    free(acc);
    free(fe0);
    free(fe1);
    free(fem);
}
