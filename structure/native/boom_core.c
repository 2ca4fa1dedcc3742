/*
 * boom_core.c -- the physics of the lumped boom (see boom_core.h for the model).
 *
 * Hand-written and reviewed; it reads the boom as data (fs_model).  structure/ calls it
 * through ctypes (structure/simulate/compiled.py), export/ compiles the same file into FMUs.
 * Portable C99 with libm only.  The order of the floating point operations mirrors the
 * numpy reference in structure/simulate/integrate.py so that the two paths agree to round-off.
 */
#include "boom_core.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- layout helpers */

static int n_dof(const fs_model *m) { return m->n_nodes + (m->base_free ? 1 : 0); }

/* Internal states of the memory laws, appended after x and v in the order of the terms. */
static int n_internal(const fs_model *m)
{
    int k, n = 0;
    for (k = 0; k < m->n_terms; ++k) n += fs_law_nstate(m->term_type[k]);
    return n;
}

int fs_n_state(const fs_model *m) { return 2 * n_dof(m) + n_internal(m); }

int fs_n_energy(const fs_model *m) { return 2 + 3 * m->n_nodes; }

/* Relative displacement d and velocity w of link j (0-based): node j+1 minus node j. */
static void link_state(const fs_model *m, const double *s, int j, double *d, double *w)
{
    const int bf = m->base_free ? 1 : 0, nd = n_dof(m);
    const int i = bf + j;                    /* index of the outer node in the state */
    double xp = 0.0, vp = 0.0;               /* inner node: fixed base at rest */
    if (j > 0 || bf) {
        xp = s[i - 1];
        vp = s[nd + i - 1];
    }
    *d = s[i] - xp;
    *w = s[nd + i] - vp;
}

/* --------------------------------------------------------------------- validation */

static int bad(char *msg, size_t len, const char *text)
{
    if (msg && len) {
        strncpy(msg, text, len - 1);
        msg[len - 1] = '\0';
    }
    return FS_BAD_MODEL;
}

static int check_table(const fs_table *t, int k, char *msg, size_t len)
{
    char buf[200];
    int i;
    if (t->nx < 2 || t->nv < 2 || !t->xc || !t->vc || !t->f) {
        snprintf(buf, sizeof buf, "table %d: needs >= 2 centres in x and v (nx=%d, nv=%d)", k,
                 t->nx, t->nv);
        return bad(msg, len, buf);
    }
    for (i = 0; i < t->nx; ++i)
        if (!isfinite(t->xc[i]) || (i > 0 && !(t->xc[i] > t->xc[i - 1]))) {
            snprintf(buf, sizeof buf, "table %d: x centres must be finite and increasing (xc[%d]=%g)",
                     k, i, t->xc[i]);
            return bad(msg, len, buf);
        }
    for (i = 0; i < t->nv; ++i)
        if (!isfinite(t->vc[i]) || (i > 0 && !(t->vc[i] > t->vc[i - 1]))) {
            snprintf(buf, sizeof buf, "table %d: v centres must be finite and increasing (vc[%d]=%g)",
                     k, i, t->vc[i]);
            return bad(msg, len, buf);
        }
    for (i = 0; i < t->nx * t->nv; ++i)
        if (!isfinite(t->f[i])) {
            snprintf(buf, sizeof buf, "table %d: force f[%d] is not finite", k, i);
            return bad(msg, len, buf);
        }
    if (!(isfinite(t->x_lo) && isfinite(t->x_hi) && t->x_lo <= t->xc[0] && t->xc[t->nx - 1] <= t->x_hi)
        || !(isfinite(t->v_lo) && isfinite(t->v_hi) && t->v_lo <= t->vc[0]
             && t->vc[t->nv - 1] <= t->v_hi)) {
        snprintf(buf, sizeof buf, "table %d: range [%g, %g] x [%g, %g] must contain the centres", k,
                 t->x_lo, t->x_hi, t->v_lo, t->v_hi);
        return bad(msg, len, buf);
    }
    if (t->extrap != FS_CLAMP && t->extrap != FS_LINEAR_EXTRAP && t->extrap != FS_ERROR) {
        snprintf(buf, sizeof buf, "table %d: extrap must be 0, 1 or 2, got %d", k, t->extrap);
        return bad(msg, len, buf);
    }
    return FS_OK;
}

int fs_check(const fs_model *m, char *msg, size_t msg_len)
{
    char buf[200];
    int i, k;
    if (msg && msg_len) msg[0] = '\0';
    if (!m) return bad(msg, msg_len, "model is NULL");
    if (m->n_nodes < 1 || !m->mass) {
        snprintf(buf, sizeof buf, "n_nodes must be >= 1 with masses, got %d", m->n_nodes);
        return bad(msg, msg_len, buf);
    }
    if (m->base_free != 0 && m->base_free != 1) {
        snprintf(buf, sizeof buf, "base_free must be 0 or 1, got %d", m->base_free);
        return bad(msg, msg_len, buf);
    }
    if (m->base_free && !(isfinite(m->base_mass) && m->base_mass > 0.0)) {
        snprintf(buf, sizeof buf, "base_mass must be finite and > 0 kg, got %g", m->base_mass);
        return bad(msg, msg_len, buf);
    }
    if (!isfinite(m->g_eff)) {
        snprintf(buf, sizeof buf, "g_eff must be finite, got %g", m->g_eff);
        return bad(msg, msg_len, buf);
    }
    for (i = 0; i < m->n_nodes; ++i)
        if (!(isfinite(m->mass[i]) && m->mass[i] > 0.0)) {
            snprintf(buf, sizeof buf, "mass[%d] (node %d) must be finite and > 0 kg, got %g", i,
                     i + 1, m->mass[i]);
            return bad(msg, msg_len, buf);
        }
    if (m->n_terms < 0 || (m->n_terms > 0 && (!m->term_link || !m->term_type || !m->term_param)))
        return bad(msg, msg_len, "n_terms must be >= 0 with term arrays");
    for (k = 0; k < m->n_terms; ++k) {
        const double *p = m->term_param + (size_t)k * FS_NPARAM;
        const int type = m->term_type[k];
        if (m->term_link[k] < 0 || m->term_link[k] >= m->n_nodes) {
            snprintf(buf, sizeof buf, "term %d: link index %d outside 0..%d", k, m->term_link[k],
                     m->n_nodes - 1);
            return bad(msg, msg_len, buf);
        }
        if (!fs_law_known(type)) {
            snprintf(buf, sizeof buf, "term %d (link %d): unknown term type %d", k,
                     m->term_link[k] + 1, type);
            return bad(msg, msg_len, buf);
        }
        for (i = 0; i < FS_NPARAM; ++i)
            if (!isfinite(p[i])) {
                snprintf(buf, sizeof buf, "term %d (link %d): parameter %d is not finite (%g)", k,
                         m->term_link[k] + 1, i, p[i]);
                return bad(msg, msg_len, buf);
            }
        for (i = 0; i < fs_law_nparam(type); ++i)
            if (fs_law_nonneg(type, i) && p[i] < 0.0) {
                snprintf(buf, sizeof buf, "term %d (link %d): %s %s must be >= 0, got %g", k,
                         m->term_link[k] + 1, fs_law_name(type), fs_law_param_name(type, i), p[i]);
                return bad(msg, msg_len, buf);
            }
    }
    if (m->n_tables < 0 || (m->n_tables > 0 && !m->tables))
        return bad(msg, msg_len, "n_tables must be >= 0 with a table array");
    for (k = 0; k < m->n_tables; ++k) {
        const int st = check_table(&m->tables[k], k, msg, msg_len);
        if (st != FS_OK) return st;
    }
    if (m->link_table)
        for (i = 0; i < m->n_nodes; ++i)
            if (m->link_table[i] < -1 || m->link_table[i] >= m->n_tables) {
                snprintf(buf, sizeof buf, "link %d: table index %d outside -1..%d", i + 1,
                         m->link_table[i], m->n_tables - 1);
                return bad(msg, msg_len, buf);
            }
    return FS_OK;
}

/* ------------------------------------------------------------------- joint laws */

/* Index i in 0..n-2 of the cell [c[i], c[i+1]] used for q (as numpy's
 * clip(searchsorted(c, q) - 1, 0, n - 2)) and the fraction along it. */
static int locate(const double *c, int n, double q, double *frac)
{
    int lo = 0, hi = n;           /* first index with c[idx] >= q, by bisection */
    while (lo < hi) {
        const int mid = lo + (hi - lo) / 2;
        if (c[mid] < q) lo = mid + 1;
        else hi = mid;
    }
    lo -= 1;
    if (lo < 0) lo = 0;
    if (lo > n - 2) lo = n - 2;
    *frac = (q - c[lo]) / (c[lo + 1] - c[lo]);
    return lo;
}

static int table_force(const fs_table *t, double d, double w, double *f)
{
    double tx, tv;
    int i, j;
    const double *g = t->f;
    if (!isfinite(d) || !isfinite(w)) return FS_NONFINITE;
    if (t->extrap == FS_CLAMP) {
        d = d < t->x_lo ? t->x_lo : (d > t->x_hi ? t->x_hi : d);
        w = w < t->v_lo ? t->v_lo : (w > t->v_hi ? t->v_hi : w);
    } else if (t->extrap == FS_ERROR) {
        if (d < t->x_lo || d > t->x_hi || w < t->v_lo || w > t->v_hi) return FS_OUT_OF_RANGE;
    }
    i = locate(t->xc, t->nx, d, &tx);
    j = locate(t->vc, t->nv, w, &tv);
    *f = (1 - tx) * (1 - tv) * g[i * t->nv + j] + tx * (1 - tv) * g[(i + 1) * t->nv + j]
         + (1 - tx) * tv * g[i * t->nv + j + 1] + tx * tv * g[(i + 1) * t->nv + j + 1];
    return FS_OK;
}

/* Link forces f[N]; with split != NULL also split[0..N) the dissipative and split[N..2N)
 * the table parts of the memoryless laws (the work on a memory law is booked from its stored
 * power, in deriv; a conservative part stores a potential, not accumulated); with zrate !=
 * NULL the rates of the internal states (zrate[0..n_internal), in the order of the terms).
 * *fail gets the failing link or -1. */
static int forces(const fs_model *m, const double *s, double *f, double *split, double *zrate,
                  int *fail)
{
    const int n = m->n_nodes, zs = 2 * n_dof(m);
    int j, k, off = 0;
    double d, w, cons, diss;
    *fail = -1;
    for (j = 0; j < n; ++j) f[j] = 0.0;
    if (split)
        for (j = 0; j < 2 * n; ++j) split[j] = 0.0;
    for (k = 0; k < m->n_terms; ++k) {
        const int nz = fs_law_nstate(m->term_type[k]);
        j = m->term_link[k];
        link_state(m, s, j, &d, &w);
        fs_term_force(m->term_type[k], m->term_param + (size_t)k * FS_NPARAM, d, w,
                      nz ? s + zs + off : NULL,
                      m->term_mode ? (int)m->term_mode[k] : FS_MODE_STATE, m->mode_reg, &cons,
                      &diss, (nz && zrate) ? zrate + off : NULL);
        f[j] += cons + diss;
        if (split && !nz) split[j] += diss;
        off += nz;
    }
    if (m->link_table)
        for (j = 0; j < n; ++j) {
            const int ti = m->link_table[j];
            double ft;
            int st;
            if (ti < 0) continue;
            link_state(m, s, j, &d, &w);
            st = table_force(&m->tables[ti], d, w, &ft);
            if (st != FS_OK) {
                *fail = j;
                return st;
            }
            f[j] += ft;
            if (split) split[n + j] += ft;
        }
    for (j = 0; j < n; ++j)
        if (!isfinite(f[j])) {
            *fail = j;
            return FS_NONFINITE;
        }
    return FS_OK;
}

int fs_link_forces(const fs_model *m, const double *state, double *f_link)
{
    int fail;
    return forces(m, state, f_link, NULL, NULL, &fail);
}

/* Derivative of the state for link forces f already computed:
 *     m_i a_i = (f_ext_i + m_i g) - f_i + f_{i+1},   m_0 a_0 = (m_0 g + f_ext_0) + f_1 (free base);
 * fext[n_dof] in the state's order: fext[0] is a free base's force, node i's is fext[bf + i - 1]. */
static int accelerate(const fs_model *m, const double *s, const double *fext, const double *f,
                      double *ds)
{
    const int n = m->n_nodes, bf = m->base_free ? 1 : 0, nd = n_dof(m);
    int i;
    for (i = 0; i < n; ++i) {
        double net = (fext[bf + i] + m->mass[i] * m->g_eff) - f[i];
        if (i + 1 < n) net += f[i + 1];
        ds[nd + bf + i] = net / m->mass[i];
    }
    if (bf) ds[nd] = ((m->base_mass * m->g_eff + fext[0]) + f[0]) / m->base_mass;
    for (i = 0; i < nd; ++i) ds[i] = s[nd + i];
    for (i = 0; i < 2 * nd; ++i)
        if (!isfinite(ds[i])) return FS_NONFINITE;
    return FS_OK;
}

/* f[N] may alias ds[0..N): accelerate reads f only before it writes ds[0..n_dof).  The
 * rates of the internal states go to ds[2 n_dof ..). */
static int deriv(const fs_model *m, const double *s, const double *fext, double *ds, double *f,
                 double *erate, int *fail)
{
    const int n = m->n_nodes, bf = m->base_free ? 1 : 0, nd = n_dof(m);
    const int nz = n_internal(m);
    int st, j;
    *fail = -1;
    if (erate) {
        /* the split goes straight into the accumulator slots, then becomes power */
        st = forces(m, s, f, erate + 2, nz ? ds + 2 * nd : NULL, fail);
    } else {
        st = forces(m, s, f, NULL, nz ? ds + 2 * nd : NULL, fail);
    }
    if (st != FS_OK) return st;
    st = accelerate(m, s, fext, f, ds);
    if (st != FS_OK) return st;
    for (j = 2 * nd; j < 2 * nd + nz; ++j)
        if (!isfinite(ds[j])) return FS_NONFINITE;
    if (erate) {
        double p_ext = bf ? fext[0] * s[nd] : 0.0, p_grav = bf ? m->base_mass * s[nd] : 0.0;
        for (j = 0; j < n; ++j) {
            const double v = s[nd + bf + j];
            double d, w;
            p_ext += fext[bf + j] * v;
            p_grav += m->mass[j] * v;
            link_state(m, s, j, &d, &w);
            erate[2 + j] *= w;
            erate[2 + n + j] *= w;
            erate[2 + 2 * n + j] = 0.0;
        }
        erate[0] = p_ext;
        erate[1] = m->g_eff * p_grav;
        if (nz) {
            /* a memory law: stored power from its states, the rest of f w dissipated */
            int k, off = 0;
            for (k = 0; k < m->n_terms; ++k) {
                const int type = m->term_type[k], nk = fs_law_nstate(type);
                const double *p = m->term_param + (size_t)k * FS_NPARAM;
                double d, w, cons, diss, pst;
                if (!nk) continue;
                j = m->term_link[k];
                link_state(m, s, j, &d, &w);
                fs_term_force(type, p, d, w, s + 2 * nd + off, FS_MODE_STATE, m->mode_reg,
                              &cons, &diss, NULL);
                pst = fs_term_power(type, p, s + 2 * nd + off, ds + 2 * nd + off);
                erate[2 + 2 * n + j] += pst;
                erate[2 + j] += (cons + diss) * w - pst;
                off += nk;
            }
        }
        for (j = 0; j < 2 + 3 * n; ++j)
            if (!isfinite(erate[j])) return FS_NONFINITE;
    }
    return FS_OK;
}

int fs_derivatives(const fs_model *m, const double *state, const double *f_ext, double *dstate,
                   double *f_link)
{
    int fail, st;
    /* without f_link the forces live in dstate[0..N) until accelerate overwrites them */
    double *f = f_link ? f_link : dstate;
    st = forces(m, state, f, NULL, n_internal(m) ? dstate + 2 * n_dof(m) : NULL, &fail);
    if (st != FS_OK) return st;
    return accelerate(m, state, f_ext, f, dstate);
}

int fs_energy_rates(const fs_model *m, const double *state, const double *f_ext, double *dstate,
                    double *erate, double *f_link)
{
    int fail;
    return deriv(m, state, f_ext, dstate, f_link ? f_link : dstate, erate, &fail);
}

/* ----------------------------------------------------------------------- RK4 */

/* One classical RK4 step with the external force linear across the step:
 *     k1 = F(t, y, f0), k2 = F(t + h/2, y + h/2 k1, fm), k3 = F(t + h/2, y + h/2 k2, fm),
 *     k4 = F(t + h, y + h k3, f1),   y+ = y + h/6 (k1 + 2 k2 + 2 k3 + k4),  fm = (f0 + f1)/2.
 * f0, f1, fm have n_dof entries (a free base's first).  work: ytmp, k, acc [ns each], fmid
 * [n_dof], f [N], then (energy only) erate, eacc [ne each]; 3 ns + n_dof + N <= 5 ns.
 * The same stages integrate the energy rates (augmented state). */
static int rk4(const fs_model *m, double h, const double *f0, const double *f1, double *y,
               double *e, double *work, int *fail)
{
    const int ns = fs_n_state(m), n = m->n_nodes, nd = n_dof(m), ne = fs_n_energy(m);
    double *ytmp = work, *k = work + ns, *acc = work + 2 * ns, *fmid = work + 3 * ns;
    double *f = fmid + nd;
    double *erate = e ? f + n : NULL, *eacc = e ? f + n + ne : NULL;
    const double h2 = 0.5 * h, h3 = h / 3.0, h6 = h / 6.0;
    int i, st, stage;
    for (i = 0; i < nd; ++i) fmid[i] = 0.5 * (f0[i] + f1[i]);
    for (i = 0; i < ns; ++i)
        if (!isfinite(y[i])) return FS_NONFINITE;
    for (stage = 0; stage < 4; ++stage) {
        const double *ys = stage == 0 ? y : ytmp;
        const double *fe = stage == 0 ? f0 : (stage == 3 ? f1 : fmid);
        const double wacc = (stage == 0 || stage == 3) ? h6 : h3;
        const double wnext = stage < 2 ? h2 : h;
        st = deriv(m, ys, fe, k, f, erate, fail);
        if (st != FS_OK) return st;
        if (stage == 0) {
            for (i = 0; i < ns; ++i) acc[i] = y[i] + wacc * k[i];
            if (e)
                for (i = 0; i < ne; ++i) eacc[i] = e[i] + wacc * erate[i];
        } else {
            for (i = 0; i < ns; ++i) acc[i] += wacc * k[i];
            if (e)
                for (i = 0; i < ne; ++i) eacc[i] += wacc * erate[i];
        }
        if (stage < 3)
            for (i = 0; i < ns; ++i) ytmp[i] = y[i] + wnext * k[i];
    }
    for (i = 0; i < ns; ++i)
        if (!isfinite(acc[i])) return FS_NONFINITE;
    memcpy(y, acc, sizeof(double) * (size_t)ns);
    if (e) memcpy(e, eacc, sizeof(double) * (size_t)ne);
    return FS_OK;
}

int fs_step(const fs_model *m, double h, const double *f_ext0, const double *f_ext1,
            double *state, double *work)
{
    int fail;
    if (!isfinite(h) || !(h > 0.0)) return FS_BAD_MODEL;
    return rk4(m, h, f_ext0, f_ext1, state, NULL, work, &fail);
}

int fs_step_energy(const fs_model *m, double h, const double *f_ext0, const double *f_ext1,
                   double *state, double *energy, double *work)
{
    int fail;
    if (!isfinite(h) || !(h > 0.0)) return FS_BAD_MODEL;
    return rk4(m, h, f_ext0, f_ext1, state, energy, work, &fail);
}

/* --------------------------------------------------------------------- driver */

static void record(const fs_model *m, const double *y, const double *e, long k, double *out_state,
                   double *out_flink, double *out_energy, int *fail, int *st)
{
    const int ns = fs_n_state(m), n = m->n_nodes, ne = fs_n_energy(m);
    memcpy(out_state + (size_t)k * ns, y, sizeof(double) * (size_t)ns);
    *st = forces(m, y, out_flink + (size_t)k * n, NULL, NULL, fail);
    if (e && out_energy) memcpy(out_energy + (size_t)k * ne, e, sizeof(double) * (size_t)ne);
}

/* ------------------------------------------------------------------ fast driver */

/* The driver's steps run through a plan made once per call of fs_run: the terms grouped in
 * batches of one type and one position within their link (the first term of every link,
 * by type, then the second ..), so that each batch is one loop with its law inlined
 * (fs_batch_get, generated from the law registry) and every link sums its terms in their
 * order, as forces() does; the link states d, w and forces f as plain arrays; the RK4
 * stages as loops of their own over restrict arrays, which vectorize (the accelerations,
 * then the positions' and the velocities' RK4 sums, then the links' dissipated work;
 * compiled at -O3, structure.simulate.compiled), the energy accumulators updated in place,
 * never copied.  Measured by callgrind on a 1000-link chain (linear + cubic + Coulomb),
 * 1000 steps: 337 million instructions with the energy balance, 287 without it, where the
 * fused-loop limit of benchmarks/boom_limit.c takes 288 (395 and 321 with the node loop
 * fused and the accumulators copied every step).  The
 * checks are hoisted out of the steps: a non-finite value, once in the state or the
 * accumulators, stays there (y + anything is not finite), so the driver checks them at each
 * output only, and a failed check (or a table's status) replays the interval from its start
 * with the checked step (rk4 above), which stops where and as rk4 stops.  The fast step
 * performs the same floating point operations as rk4 in the same order: the two give the
 * same numbers bit for bit.  Boom with memory laws or Model Exchange modes use rk4. */
typedef struct {
    int n_batch, n_tab, n_drv;
    int n_first;                    /* batches 0 .. n_first-1 hold every link's first term */
    int *btype, *bstart, *bcount;   /* batch b: its law, first entry, number of entries */
    fs_batch_fn *bfn;               /* batch b's loop, without (b) and with (n_batch + b)
                                     * the dissipative part summed */
    int *bpoff;                     /* batch b's parameters at bpar + bpoff[b] */
    int *blink;                     /* entries: link index */
    int *tlink;                     /* links with a table, in order */
    int *drv;                       /* driven nodes 0..N-1, increasing, once each */
    double *bpar;                   /* entries' parameters, fs_law_nparam each, in batch order */
    double *d, *w, *f, *cd, *ft, *fm, *mg, *an;  /* [N] link states, forces, dissipative
                                                  * and table parts, m_i g, the nodes'
                                                  * accelerations; fm [n_dof] */
    double *acc, *ytmp, *eacc;      /* [ns], [ns], [2 ne]: the stages' energy sums, in turn */
    void *ints, *dbls;
} fast_plan;

static void fast_free(fast_plan *P)
{
    free(P->ints);
    free(P->dbls);
    free(P->bfn);
}

/* 1 and a plan when the fast step applies (no memory law, no modes); 0 when rk4 must run;
 * -1 when out of memory. */
static int fast_make(const fs_model *m, int n_driven, const int *driven, fast_plan *P)
{
    const int n = m->n_nodes, nt = m->n_terms, nd = n_dof(m), ns = fs_n_state(m);
    const int ne = fs_n_energy(m);
    int b, k, j, pos, type, maxpos = 0, *cnt, *tpos, nb = 0, ne_ = 0, cnt0 = 0, np_ = 0;
    unsigned char present[65] = {0};
    memset(P, 0, sizeof *P);
    if (m->term_mode || n_internal(m) > 0) return 0;
    for (k = 0; k < nt; ++k) {
        type = m->term_type[k];
        if (!fs_law_known(type) || fs_law_nstate(type) > 0 || type < 0 || type > 64) return 0;
        present[type] = 1;
    }
    /* ints: btype, bstart, bcount (nt + 1 each), blink (nt), tlink (n), drv (n), and
     * scratch cnt (n) and tpos (nt) */
    P->ints = malloc(sizeof(int) * (size_t)(6 * nt + 3 * n + 4));
    P->dbls = malloc(sizeof(double)
                     * (size_t)(FS_NPARAM * nt + 7 * n + nd + 2 * ns + 2 * ne + 1));
    if (!P->ints || !P->dbls) {
        fast_free(P);
        return -1;
    }
    P->btype = (int *)P->ints;
    P->bstart = P->btype + nt + 1;
    P->bcount = P->bstart + nt + 1;
    P->bpoff = P->bcount + nt + 1;
    P->blink = P->bpoff + nt + 1;
    P->tlink = P->blink + nt;
    P->drv = P->tlink + n;
    cnt = P->drv + n;
    tpos = cnt + n;
    P->bpar = (double *)P->dbls;
    for (j = 0; j < n; ++j) cnt[j] = 0;
    for (k = 0; k < nt; ++k) {
        tpos[k] = cnt[m->term_link[k]]++;
        if (tpos[k] + 1 > maxpos) maxpos = tpos[k] + 1;
        if (tpos[k] == 0) ++cnt0;
    }
    for (pos = 0; pos < maxpos; ++pos)
        for (type = 0; type <= 64; ++type) {
            const int first = ne_, np = fs_law_nparam(type), off = np_;
            if (!present[type]) continue;
            for (k = 0; k < nt; ++k)
                if (tpos[k] == pos && m->term_type[k] == type) {
                    P->blink[ne_] = m->term_link[k];
                    memcpy(P->bpar + np_, m->term_param + (size_t)FS_NPARAM * k,
                           sizeof(double) * (size_t)np);
                    np_ += np;
                    ++ne_;
                }
            if (ne_ > first) {
                P->btype[nb] = type;
                P->bstart[nb] = first;
                P->bcount[nb] = ne_ - first;
                P->bpoff[nb] = off;
                ++nb;
            }
        }
    P->n_batch = nb;
    /* when every link has a term, the batches of the first terms start the sums */
    for (j = 0; j < n && cnt[j] > 0; ++j) continue;
    if (j == n)
        while (P->n_first < nb && P->bstart[P->n_first] < cnt0) ++P->n_first;
    /* each batch's loop, looked up once */
    P->bfn = malloc(sizeof(fs_batch_fn) * (size_t)(2 * nb + 1));
    if (!P->bfn) {
        fast_free(P);
        return -1;
    }
    for (b = 0; b < nb; ++b) {
        P->bfn[b] = fs_batch_get(P->btype[b], b < P->n_first, 0);
        P->bfn[nb + b] = fs_batch_get(P->btype[b], b < P->n_first, 1);
    }
    if (m->link_table)
        for (j = 0; j < n; ++j)
            if (m->link_table[j] >= 0) P->tlink[P->n_tab++] = j;
    for (j = 0; j < n; ++j) cnt[j] = 0;
    for (k = 0; k < n_driven; ++k)
        if (driven[k] >= 0) cnt[driven[k]] = 1;
    for (j = 0; j < n; ++j)
        if (cnt[j]) P->drv[P->n_drv++] = j;
    P->d = P->bpar + (size_t)FS_NPARAM * nt;
    P->w = P->d + n;
    P->f = P->w + n;
    P->cd = P->f + n;
    P->ft = P->cd + n;
    P->mg = P->ft + n;
    P->an = P->mg + n;
    P->fm = P->an + n;
    P->acc = P->fm + nd;
    P->ytmp = P->acc + ns;
    P->eacc = P->ytmp + ns;
    for (j = 0; j < nd; ++j) P->fm[j] = 0.0;
    for (j = 0; j < n; ++j) P->mg[j] = m->mass[j] * m->g_eff;
    return 1;
}

/* Link states and forces at state s into P->d, P->w, P->f (with split: the dissipative and
 * table parts into P->cd, P->ft); the status of the tables. */
static int fast_forces(const fs_model *m, fast_plan *P, const double *s, int split)
{
    const int n = m->n_nodes, bf = m->base_free ? 1 : 0, nd = n_dof(m);
    const double *x = s, *v = s + nd;
    double *restrict d = P->d, *restrict w = P->w, *restrict f = P->f;
    double *restrict cd = P->cd;
    int j, b, st = FS_OK;
    /* x_{j-1} of a fixed base is 0: d = x - 0.0, as link_state computes it */
    d[0] = x[bf] - (bf ? x[0] : 0.0);
    w[0] = v[bf] - (bf ? v[0] : 0.0);
    for (j = 1; j < n; ++j) {
        d[j] = x[bf + j] - x[bf + j - 1];
        w[j] = v[bf + j] - v[bf + j - 1];
    }
    if (!P->n_first) {   /* a link without terms: the sums start from zero here */
        for (j = 0; j < n; ++j) f[j] = 0.0;
        if (split)
            for (j = 0; j < n; ++j) cd[j] = 0.0;
    }
    for (b = 0; b < P->n_batch; ++b)
        P->bfn[split ? P->n_batch + b : b](P->bcount[b], P->blink + P->bstart[b],
                                            P->bpar + P->bpoff[b], d, w, f, cd);
    for (b = 0; b < P->n_tab; ++b) {
        double fv = 0.0;
        const int jt = P->tlink[b];
        const int ts = table_force(&m->tables[m->link_table[jt]], d[jt], w[jt], &fv);
        if (ts != FS_OK) st = ts;
        f[jt] += fv;
        P->ft[jt] = 0.0 + fv;
    }
    return st;
}

/* chains of this many nodes and more take the split node loops below (measured by
 * bench_boom.py --instructions and callgrind: the fused loop is cheaper below 6 nodes) */
#ifndef FS_SPLIT_NODES
#define FS_SPLIT_NODES 6
#endif

/* The node loops of a fast stage, each a loop of its own over restrict arrays, so that it
 * vectorizes (the same operations per element as rk4, in its order).  Node i's acceleration
 * a[i] = ((fe[i] + mg[i]) - f[i] + f[i + 1]) / mass[i] (no f[n]). */
static void node_accel(int n, const double *restrict fe, const double *restrict mg,
                       const double *restrict f, const double *restrict mass, double *restrict a)
{
    int i;
    for (i = 0; i + 1 < n; ++i) {
        double net = (fe[i] + mg[i]) - f[i];
        net += f[i + 1];
        a[i] = net / mass[i];
    }
    if (n > 0) a[n - 1] = ((fe[n - 1] + mg[n - 1]) - f[n - 1]) / mass[n - 1];
}

/* stage 0: acc = y + wacc k, yt = y + wnext k */
static void stage_first(int n, double wacc, double wnext, const double *restrict y,
                        const double *restrict k, double *restrict acc, double *restrict yt)
{
    int i;
    for (i = 0; i < n; ++i) {
        acc[i] = y[i] + wacc * k[i];
        yt[i] = y[i] + wnext * k[i];
    }
}

/* stages 1 and 2: acc += wacc k, yt = y + wnext k */
static void stage_middle(int n, double wacc, double wnext, const double *restrict y,
                         const double *restrict k, double *restrict acc, double *restrict yt)
{
    int i;
    for (i = 0; i < n; ++i) {
        acc[i] += wacc * k[i];
        yt[i] = y[i] + wnext * k[i];
    }
}

/* the last stage, and a link's work at every stage: out = acc + wacc (p k) (p NULL: k alone) */
static void stage_last(int n, double wacc, const double *restrict acc, const double *restrict p,
                       const double *restrict k, double *restrict out)
{
    int i;
    if (p)
        for (i = 0; i < n; ++i) out[i] = acc[i] + wacc * (p[i] * k[i]);
    else
        for (i = 0; i < n; ++i) out[i] = acc[i] + wacc * k[i];
}

/* One fast RK4 step of state y (and energy e, or NULL) in place; f0, f1 [n_dof] as rk4's.
 * Returns the tables' status (a non-finite value is left for the caller to find). */
static int fast_step(const fs_model *m, fast_plan *P, double h, const double *f0,
                     const double *f1, double *y, double *e)
{
    const int n = m->n_nodes, bf = m->base_free ? 1 : 0, nd = n_dof(m);
    const double h2 = 0.5 * h, h3 = h / 3.0, h6 = h / 6.0, g = m->g_eff;
    /* f, w, cd change in fast_forces, acc and yt are read and written: no restrict */
    const double *restrict mass = m->mass, *restrict mg = P->mg;
    const double *f = P->f, *w = P->w, *cd = P->cd;
    double *acc = P->acc, *ea = P->eacc, *eb = P->eacc + fs_n_energy(m), *yt = P->ytmp;
    double *fm = P->fm;
    int i, q, stage, st = FS_OK;
    if (bf) fm[0] = 0.5 * (f0[0] + f1[0]);
    for (i = 0; i < P->n_drv; ++i) {
        q = bf + P->drv[i];
        fm[q] = 0.5 * (f0[q] + f1[q]);
    }
    for (stage = 0; stage < 4; ++stage) {
        const double *ys = stage == 0 ? y : yt;
        const double *fe = stage == 0 ? f0 : (stage == 3 ? f1 : fm);
        const double *vs = ys + nd;
        const double wacc = (stage == 0 || stage == 3) ? h6 : h3;
        const double wnext = stage < 2 ? h2 : h;
        /* the last stage writes the step's result into y and e (rk4 keeps them in acc) */
        double *xo = stage == 3 ? y : acc, *vo = xo + nd;
        /* the energy sums pass e -> ea -> eb -> ea -> e, each stage writing a new array from
         * the last one (es), so that every update is out = in + wacc rate over restrict
         * arrays, as rk4's: an accumulator without a rate keeps e's value, and the entries
         * of ea and eb without a rate are never read */
        double *eo = stage == 3 ? e : (stage == 1 ? eb : ea);
        const double *es = stage == 0 ? e : (stage == 2 ? eb : ea);
        const int ts = fast_forces(m, P, ys, e != NULL);
        if (ts != FS_OK) st = ts;
        if (e) {
            /* energy rates in rk4's order (deriv), fused into the accumulators */
            double p_ext = bf ? fe[0] * vs[0] : 0.0, p_grav = bf ? m->base_mass * vs[0] : 0.0;
            for (i = 0; i < P->n_drv; ++i) {
                q = bf + P->drv[i];
                p_ext += fe[q] * vs[q];
            }
            eo[0] = es[0] + wacc * p_ext;
            if (g != 0.0) {
                for (i = 0; i < n; ++i) p_grav += mass[i] * vs[bf + i];
                eo[1] = es[1] + wacc * (g * p_grav);
            }
            for (i = 0; i < P->n_tab; ++i) {
                const int jt = P->tlink[i];
                eo[2 + n + jt] = es[2 + n + jt] + wacc * (P->ft[jt] * w[jt]);
            }
        }
        if (bf) {
            const double a = ((m->base_mass * g + fe[0]) + f[0]) / m->base_mass;
            const double kx = vs[0];
            if (stage == 0) {
                xo[0] = y[0] + wacc * kx;
                vo[0] = y[nd] + wacc * a;
            } else {
                xo[0] = acc[0] + wacc * kx;
                vo[0] = acc[nd] + wacc * a;
            }
            if (stage < 3) {
                yt[0] = y[0] + wnext * kx;
                yt[nd] = y[nd] + wnext * a;
            }
        }
        /* node i is state entry q = bf + i: its rates k_x = v, k_v = a = ((f_ext + m g) - f_i
         * + f_{i+1}) / m; stage 0 starts from y, the stages after it add to acc, the last one
         * writes y.  The positions' rates are read (vs, in yt at stages 1, 2) before the
         * velocities' entries of yt are written */
        if (n < FS_SPLIT_NODES) {
            /* a short chain: one fused loop (its loop overheads dominate the split loops') */
#define FS_NODE_LOOP(BODY)                                                                    \
            for (i = 0; i < n; ++i) {                                                         \
                double net = (fe[bf + i] + mg[i]) - f[i], a;                                  \
                q = bf + i;                                                                   \
                if (i + 1 < n) net += f[i + 1];                                               \
                a = net / mass[i];                                                            \
                BODY                                                                          \
            }
#define FS_FIRST                                                                              \
            acc[q] = y[q] + wacc * vs[q];                                                     \
            acc[nd + q] = y[nd + q] + wacc * a;                                               \
            yt[q] = y[q] + wnext * vs[q];                                                     \
            yt[nd + q] = y[nd + q] + wnext * a;
#define FS_MIDDLE                                                                             \
            acc[q] += wacc * vs[q];                                                           \
            acc[nd + q] += wacc * a;                                                          \
            yt[q] = y[q] + wnext * vs[q];                                                     \
            yt[nd + q] = y[nd + q] + wnext * a;
#define FS_LAST                                                                               \
            xo[q] = acc[q] + wacc * vs[q];                                                    \
            vo[q] = acc[nd + q] + wacc * a;
#define FS_WORK eo[2 + i] = es[2 + i] + wacc * (cd[i] * w[i]);
            /* FS_FIRST and FS_MIDDLE read v (vs[q]) before they write it (yt[nd + q]) */
            if (e) {
                if (stage == 0) FS_NODE_LOOP(FS_FIRST FS_WORK)
                else if (stage < 3) FS_NODE_LOOP(FS_MIDDLE FS_WORK)
                else FS_NODE_LOOP(FS_LAST FS_WORK)
            } else {
                if (stage == 0) FS_NODE_LOOP(FS_FIRST)
                else if (stage < 3) FS_NODE_LOOP(FS_MIDDLE)
                else FS_NODE_LOOP(FS_LAST)
            }
#undef FS_WORK
#undef FS_NODE_LOOP
#undef FS_FIRST
#undef FS_MIDDLE
#undef FS_LAST
            continue;
        }
        node_accel(n, fe + bf, mg, f, mass, P->an);
        if (stage == 0) {
            stage_first(n, wacc, wnext, y + bf, vs + bf, acc + bf, yt + bf);
            stage_first(n, wacc, wnext, y + nd + bf, P->an, acc + nd + bf, yt + nd + bf);
        } else if (stage < 3) {
            stage_middle(n, wacc, wnext, y + bf, vs + bf, acc + bf, yt + bf);
            stage_middle(n, wacc, wnext, y + nd + bf, P->an, acc + nd + bf, yt + nd + bf);
        } else {
            stage_last(n, wacc, acc + bf, NULL, vs + bf, xo + bf);
            stage_last(n, wacc, acc + nd + bf, NULL, P->an, vo + bf);
        }
        /* link i's dissipated work over the stage (the same operations as rk4) */
        if (e) stage_last(n, wacc, es + 2, cd, w, eo + 2);
    }
    return st;
}

/* 1 when a[0..n) are all finite (x - x is 0 for a finite x, NaN otherwise). */
static int all_finite(const double *a, int n)
{
    double s0 = 0.0, s1 = 0.0;
    int i;
    for (i = 0; i + 1 < n; i += 2) {
        s0 += a[i] - a[i];
        s1 += a[i + 1] - a[i + 1];
    }
    if (i < n) s0 += a[i] - a[i];
    return (s0 + s1) == 0.0;
}

int fs_run(const fs_model *m, double h, long n_steps, int n_driven, const int *driven,
           const double *f_drv, long out_every, double *state, double *energy,
           double *out_state, double *out_flink, double *out_energy, long *n_done,
           int *fail_link)
{
    const int ns = fs_n_state(m), n = m->n_nodes, nd = n_dof(m), ne = fs_n_energy(m);
    const int bf = m->base_free ? 1 : 0;
    double *work, *fa, *fb, *ck;
    fast_plan P;
    long step, s0;
    int st = FS_OK, i, fast;
    *n_done = 0;
    *fail_link = -1;
    if (!isfinite(h) || !(h > 0.0) || n_steps < 0 || out_every < 1 || n_steps % out_every != 0
        || n_driven < 0 || n_driven > nd)
        return FS_BAD_MODEL;
    for (i = 0; i < n_driven; ++i)
        if (driven[i] < -bf || driven[i] >= n) return FS_BAD_MODEL;
    fast = fast_make(m, n_driven, driven, &P);
    if (fast < 0) return FS_NO_MEMORY;
    work = (double *)calloc((size_t)(5 * ns + 2 * ne + 2 * nd + ns + ne), sizeof(double));
    if (!work) {
        if (fast) fast_free(&P);
        return FS_NO_MEMORY;
    }
    fa = work + 5 * ns + 2 * ne;   /* full external force vectors f_ext[n_dof] at the step ends */
    fb = fa + nd;
    ck = fb + nd;                  /* the state and energy at the last output (a replay's start) */
    record(m, state, energy, 0, out_state, out_flink, out_energy, fail_link, &st);
    if (st != FS_OK) *n_done = -1;   /* not even the initial output is valid */
    for (s0 = 0; s0 < n_steps && st == FS_OK; s0 += out_every) {
        const long s1 = s0 + out_every;
        int ok = fast;
        if (fast) {
            int ts = FS_OK;
            memcpy(ck, state, sizeof(double) * (size_t)ns);
            if (energy) memcpy(ck + ns, energy, sizeof(double) * (size_t)ne);
            for (step = s0; step < s1; ++step) {
                const double *r0 = f_drv + (size_t)step * n_driven, *r1 = r0 + n_driven;
                for (i = 0; i < n_driven; ++i) {
                    fa[bf + driven[i]] = r0[i];
                    fb[bf + driven[i]] = r1[i];
                }
                if (fast_step(m, &P, h, fa, fb, state, energy) != FS_OK) ts = FS_OUT_OF_RANGE;
            }
            ok = ts == FS_OK && all_finite(state, ns) && (!energy || all_finite(energy, ne));
            if (ok) {
                /* the output: fast link forces, or record's verdict when they fail */
                const long k = s1 / out_every;
                if (fast_forces(m, &P, state, 0) == FS_OK && all_finite(P.f, n)) {
                    memcpy(out_state + (size_t)k * ns, state, sizeof(double) * (size_t)ns);
                    memcpy(out_flink + (size_t)k * n, P.f, sizeof(double) * (size_t)n);
                    if (energy && out_energy)
                        memcpy(out_energy + (size_t)k * ne, energy, sizeof(double) * (size_t)ne);
                    *n_done = s1;
                } else {
                    record(m, state, energy, k, out_state, out_flink, out_energy, fail_link,
                           &st);
                    *n_done = st == FS_OK ? s1 : s1 - 1;
                }
                continue;
            }
            /* replay the interval with the checked step */
            memcpy(state, ck, sizeof(double) * (size_t)ns);
            if (energy) memcpy(energy, ck + ns, sizeof(double) * (size_t)ne);
        }
        for (step = s0; step < s1 && st == FS_OK; ++step) {
            const double *r0 = f_drv + (size_t)step * n_driven, *r1 = r0 + n_driven;
            for (i = 0; i < n_driven; ++i) {
                /* node driven[i] is entry bf + driven[i]; a free base (-1) is entry 0 */
                fa[bf + driven[i]] = r0[i];
                fb[bf + driven[i]] = r1[i];
            }
            st = rk4(m, h, fa, fb, state, energy, work, fail_link);
            if (st != FS_OK) break;
            *n_done = step + 1;
            if ((step + 1) % out_every == 0) {
                record(m, state, energy, (step + 1) / out_every, out_state, out_flink, out_energy,
                       fail_link, &st);
                /* an output whose link forces fail is not valid: do not count its step */
                if (st != FS_OK) *n_done = step;
            }
        }
    }
    if (fast) fast_free(&P);
    free(work);
    return st;
}
