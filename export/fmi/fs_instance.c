/*
 * fs_instance.c -- one running boom behind the FMI wrappers (see fs_instance.h).
 *
 * All mutable data of an instance lives in one array of doubles, buf (time, flags,
 * parameters, state, inputs, modes), so that an FMU state snapshot is one copy and a
 * restored instance is bit for bit the saved one.  The instance has fixed-size arrays
 * (the boom's sizes are compile-time constants of boom_data.h): one allocation each,
 * nothing to leak.
 */
#include "fs_instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "boom_data.h"

#define N FS_DATA_N_NODES
#define NS FS_DATA_N_STATE
#define NT FS_DATA_N_TERMS
#define NE FS_DATA_N_EVENT
#define ND FS_DATA_N_DOF  /* state: x[ND], v[ND], then memory-law states */
/* inputs force[i]: one per degree of freedom, in the state's order (force[0], a free
 * base's, first), exactly the core's f_ext[n_dof] (boom_core.h) */
#define NF ND
#define ALEN(n) ((n) > 0 ? (n) : 1)

/* buf layout */
enum { B_TIME = 0, B_TERMINATED, B_BASE_MASS, B_G, B_OFFLOAD, B_V_REG, B_HEAD };
#define B_STATE B_HEAD
#define B_MASS (B_STATE + NS)
#define B_PARAM (B_MASS + N)
#define B_FORCE (B_PARAM + FS_NPARAM * NT)
#define B_DFORCE (B_FORCE + NF)
#define B_MODE (B_DFORCE + NF)
#define B_LEN (B_MODE + NT)

/* variable classes, by value reference */
enum {
    C_NONE = 0, C_TIME, C_FORCE, C_STATE, C_DER, C_LINK_FORCE, C_MASS, C_BASE_MASS, C_G,
    C_OFFLOAD, C_V_REG, C_PARAM, C_EVENT
};

#define SNAP_MAGIC 0x46534d55u /* "FSMU" */

#define SNAP_TOKEN_LEN 48

/* An FMU state.  The header (magic, size, token) comes first and has the same layout in
 * every forcestate FMU, so a state of another FMU is recognised before anything past it is
 * read; the token (this FMU's GUID / instantiation token) tells two FMUs of equal sizes
 * apart. */
typedef struct {
    unsigned magic;
    unsigned n_buf;
    char token[SNAP_TOKEN_LEN];
    int phase;
    int checked;
    double buf[B_LEN];
} fsi_snap;

struct fsi_instance {
    char name[256];
    int kind, phase, logging_on;
    int checked;        /* parameters passed fs_check since their last change */
    int derived_valid;  /* flink, dstate belong to the present state, inputs, parameters */
    int warned[ALEN(N)];/* a table link left its range under clamp/linear: warned once */
    fsi_log_fn log;
    void *log_env;
    fsi_calloc_fn mem_calloc;
    fsi_free_fn mem_free;
    fsi_poll_fn poll;   /* asked every FSI_POLL_EVERY sub-steps whether to return early */
    void *poll_env;
    int early;          /* the last doStep returned early */
    fs_model model, me_model;  /* me_model: the same boom, its switching laws held in their
                                * Model Exchange modes (buf[B_MODE + k]) */
    double buf[B_LEN];
    double flink[N], dstate[NS], work[5 * NS + 4 * N], save[NS], f0[NF], f1[NF];
};

/* ------------------------------------------------------------------ generated data */

int fsi_n_state(void) { return NS; }
int fsi_n_event(void) { return NE; }
int fsi_n_nodes(void) { return N; }
const char *fsi_token(void) { return FS_DATA_TOKEN; }
int fsi_kind(const fsi_instance *inst) { return inst->kind; }

static const char *phase_name(int p)
{
    static const char *const names[] = {"Instantiated", "Initialization Mode", "Step Mode",
                                        "Event Mode", "Continuous-Time Mode", "Terminated",
                                        "Error"};
    return (p >= 0 && p <= FSI_FAILED) ? names[p] : "?";
}

/* ------------------------------------------------------------------- live handles */

/* A fixed table of the live instance pointers.  Slots are claimed and released with atomic
 * compare-and-swap, and a lookup only compares pointer values: a freed pointer is never
 * dereferenced.  live_end is one past the highest slot ever used, which keeps the scan as
 * short as the number of instances alive together. */
static void *volatile live_table[FSI_MAX_LIVE];
static volatile int live_end;

#if defined(__GNUC__)
#define CAS_PTR(p, old, new) __sync_bool_compare_and_swap((p), (old), (new))
#define CAS_INT(p, old, new) __sync_bool_compare_and_swap((p), (old), (new))
#else
static int cas_ptr(void *volatile *p, void *old, void *new_)
{
    if (*p != old) return 0;
    *p = new_;
    return 1;
}
static int cas_int(volatile int *p, int old, int new_)
{
    if (*p != old) return 0;
    *p = new_;
    return 1;
}
#define CAS_PTR(p, old, new) cas_ptr((p), (old), (new))
#define CAS_INT(p, old, new) cas_int((p), (old), (new))
#endif

int fsi_handle_add(void *handle)
{
    int i, end;
    if (!handle) return 0;
    for (i = 0; i < FSI_MAX_LIVE; ++i) {
        if (live_table[i] == NULL && CAS_PTR(&live_table[i], NULL, handle)) {
            while ((end = live_end) < i + 1 && !CAS_INT(&live_end, end, i + 1)) {}
            return 1;
        }
    }
    return 0;
}

int fsi_handle_live(const void *handle)
{
    int i, end = live_end;
    if (!handle) return 0;
    for (i = 0; i < end; ++i)
        if (live_table[i] == handle) return 1;
    return 0;
}

int fsi_handle_remove(void *handle)
{
    int i, end = live_end;
    if (!handle) return 0;
    for (i = 0; i < end; ++i)
        if (live_table[i] == handle && CAS_PTR(&live_table[i], handle, NULL)) return 1;
    return 0;
}

/* ------------------------------------------------------------------------ logging */

static void say(fsi_instance *inst, int status, const char *fmt, ...)
{
    static const char *const cats[] = {"logEvents", "logStatusWarning", "logStatusDiscard",
                                       "logStatusError", "logStatusFatal"};
    char msg[600];
    va_list ap;
    if (!inst || !inst->log) return;
    /* errors, discards and warnings always reach the logger; events only when asked for */
    if (status == FSI_OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    inst->log(inst->log_env, inst->name, status, cats[status < 0 || status > 4 ? 3 : status], msg);
}

static const char *vr_name(unsigned vr)
{
    return vr < FS_VR_END && fs_data_names[vr] ? fs_data_names[vr] : "?";
}

/* -------------------------------------------------------------------------- model */

static void sync_model(fsi_instance *inst)
{
    double *b = inst->buf;
    inst->model.base_mass = b[B_BASE_MASS];
    inst->model.g_eff = b[B_G] * (1.0 - b[B_OFFLOAD]);
    inst->me_model.base_mass = inst->model.base_mass;
    inst->me_model.g_eff = inst->model.g_eff;
    inst->me_model.mode_reg = b[B_V_REG];
    inst->checked = 0;
    inst->derived_valid = 0;
}

static void init_buf(fsi_instance *inst)
{
    double *b = inst->buf;
    int i;
    memset(b, 0, sizeof inst->buf);
    b[B_BASE_MASS] = fs_data_base_mass;
    b[B_G] = fs_data_g;
    b[B_OFFLOAD] = fs_data_offload;
    b[B_V_REG] = fs_data_v_reg;
    for (i = 0; i < NS; ++i) b[B_STATE + i] = fs_data_state0[i];
    for (i = 0; i < N; ++i) b[B_MASS + i] = fs_data_mass[i];
    for (i = 0; i < FS_NPARAM * NT; ++i) b[B_PARAM + i] = fs_data_param[i];
    for (i = 0; i < N; ++i) inst->warned[i] = 0;
    sync_model(inst);
}

static void setup_model(fsi_instance *inst)
{
    fs_model *m = &inst->model;
    m->n_nodes = N;
    m->base_free = FS_DATA_BASE_FREE;
    m->mass = inst->buf + B_MASS;
    m->n_terms = NT;
    m->term_link = fs_data_term_link;
    m->term_type = fs_data_term_type;
    m->term_param = inst->buf + B_PARAM;
    m->n_tables = FS_DATA_N_TABLES;
    m->tables = fs_data_tables;
    m->link_table = fs_data_link_table;
    m->term_mode = NULL;
    m->mode_reg = 0.0;
    inst->me_model = *m;
    inst->me_model.term_mode = inst->buf + B_MODE;
    inst->me_model.mode_reg = inst->buf[B_V_REG];
}

/* Relative displacement d and velocity w of link j (0-based) in a state. */
static void link_state(const double *s, int j, double *d, double *w)
{
    const int i = FS_DATA_BASE_FREE + j;
    double xp = 0.0, vp = 0.0;
    if (j > 0 || FS_DATA_BASE_FREE) {
        xp = s[i - 1];
        vp = s[ND + i - 1];
    }
    *d = s[i] - xp;
    *w = s[ND + i] - vp;
}

/* The half width of term k's switch band: its band parameter, or for a velocity step of
 * zero width (ideal Coulomb friction) the regularisation v_reg. */
static double band_width(const fsi_instance *inst, int k)
{
    const int ty = fs_data_term_type[k], slot = fs_law_band_slot(ty);
    const double a = slot >= 0 ? inst->buf[B_PARAM + FS_NPARAM * k + slot] : 0.0;
    return fs_law_switch(ty) == FS_SWITCH_V && !(a > 0.0) ? inst->buf[B_V_REG] : a;
}

static const fs_model *active_model(fsi_instance *inst)
{
    if (inst->kind == FSI_ME) return &inst->me_model;
    return &inst->model;
}

/* Which link of a table under policy "error" is leaving its range: the first whose state
 * one explicit Euler step ahead is outside, else the one closest to its border. */
static int leaving_link(fsi_instance *inst, double h, double *d_out, double *w_out)
{
    double ds[NS], fl[N], s1[NS];
    int j, i, best = -1;
    double best_margin = HUGE_VAL;
    const double *s = inst->buf + B_STATE;
    if (fs_derivatives(&inst->model, s, inst->buf + B_FORCE, ds, fl) != FS_OK)
        for (i = 0; i < NS; ++i) ds[i] = 0.0;
    for (i = 0; i < NS; ++i) s1[i] = s[i] + h * ds[i];
    for (j = 0; j < N; ++j) {
        const int ti = fs_data_link_table[j];
        const fs_table *t;
        double d, w, m;
        if (ti < 0 || fs_data_tables[ti].extrap != FS_ERROR) continue;
        t = &fs_data_tables[ti];
        link_state(s1, j, &d, &w);
        m = fmin(fmin((d - t->x_lo) / (t->x_hi - t->x_lo), (t->x_hi - d) / (t->x_hi - t->x_lo)),
                 fmin((w - t->v_lo) / (t->v_hi - t->v_lo), (t->v_hi - w) / (t->v_hi - t->v_lo)));
        if (m < best_margin) {
            best_margin = m;
            best = j;
            *d_out = d;
            *w_out = w;
        }
    }
    return best;
}

static int report_core(fsi_instance *inst, int st, const char *where)
{
    double d = 0.0, w = 0.0;
    int j;
    if (st == FS_OK) return FSI_OK;
    if (st == FS_OUT_OF_RANGE) {
        j = leaving_link(inst, FS_DATA_STEP, &d, &w);
        if (j >= 0) {
            const fs_table *t = &fs_data_tables[fs_data_link_table[j]];
            say(inst, FSI_DISCARD,
                "%s: at t = %.17g s link %d (a table joint, extrapolation policy 'error') is "
                "leaving the range it was measured over: d = %g m, w = %g m/s, valid "
                "d in [%g, %g] m, w in [%g, %g] m/s",
                where, inst->buf[B_TIME], j + 1, d, w, t->x_lo, t->x_hi, t->v_lo, t->v_hi);
        } else {
            say(inst, FSI_DISCARD, "%s: at t = %.17g s a table joint left its valid range",
                where, inst->buf[B_TIME]);
        }
        return FSI_DISCARD;
    }
    if (st == FS_NONFINITE) {
        say(inst, FSI_ERROR,
            "%s: at t = %.17g s the state, an input or a link force became non-finite "
            "(the integration diverges: reduce the step or check the parameters)",
            where, inst->buf[B_TIME]);
        return FSI_ERROR;
    }
    say(inst, FSI_ERROR, "%s: the boom core failed (status %d)", where, st);
    return FSI_ERROR;
}

static int check_model(fsi_instance *inst, const char *where)
{
    char msg[256];
    int k;
    if (inst->checked) return FSI_OK;
    if (fs_check(&inst->model, msg, sizeof msg) != FS_OK) {
        say(inst, FSI_ERROR, "%s: invalid parameters: %s", where, msg);
        return FSI_ERROR;
    }
    if (inst->kind == FSI_ME)
        for (k = 0; k < NT; ++k)
            if (fs_law_switch(fs_data_term_type[k]) == FS_SWITCH_V && !(band_width(inst, k) > 0.0)) {
                say(inst, FSI_ERROR,
                    "%s: link %d has an ideal velocity step (%s, v_slip = 0): Model Exchange needs "
                    "the regularisation coulomb_v_reg > 0 m/s, got %g",
                    where, fs_data_term_link[k] + 1, fs_law_name(fs_data_term_type[k]),
                    inst->buf[B_V_REG]);
                return FSI_ERROR;
            }
    inst->checked = 1;
    return FSI_OK;
}

static int ensure_derived(fsi_instance *inst, const char *where)
{
    int st;
    if (inst->derived_valid) return FSI_OK;
    st = fs_derivatives(active_model(inst), inst->buf + B_STATE, inst->buf + B_FORCE,
                        inst->dstate, inst->flink);
    if (st != FS_OK) return report_core(inst, st, where);
    inst->derived_valid = 1;
    return FSI_OK;
}

/* ------------------------------------------------------------------- life cycle */

fsi_instance *fsi_new(const char *name, int kind, const char *token, fsi_log_fn log,
                      void *log_env, int logging_on, fsi_calloc_fn mem_calloc,
                      fsi_free_fn mem_free)
{
    fsi_instance *inst;
    char msg[300];
    const char *nm = name ? name : "";
    if (!mem_calloc || !mem_free) {
        mem_calloc = calloc;
        mem_free = free;
    }
    if ((kind == FSI_CS && !FS_DATA_CS) || (kind == FSI_ME && !FS_DATA_ME)
        || (kind != FSI_CS && kind != FSI_ME)) {
        if (log) {
            snprintf(msg, sizeof msg, "instantiate: this FMU does not provide %s",
                     kind == FSI_ME ? "Model Exchange" : "Co-Simulation");
            log(log_env, nm, FSI_ERROR, "logStatusError", msg);
        }
        return NULL;
    }
    if (!token || strcmp(token, FS_DATA_TOKEN) != 0) {
        if (log) {
            snprintf(msg, sizeof msg,
                     "instantiate: GUID / instantiation token '%.80s' does not match this "
                     "FMU's %s", token ? token : "(null)", FS_DATA_TOKEN);
            log(log_env, nm, FSI_ERROR, "logStatusError", msg);
        }
        return NULL;
    }
    inst = (fsi_instance *)mem_calloc(1, sizeof(fsi_instance));
    if (!inst) {
        if (log) log(log_env, nm, FSI_FATAL, "logStatusFatal", "instantiate: out of memory");
        return NULL;
    }
    strncpy(inst->name, nm, sizeof inst->name - 1);
    inst->kind = kind;
    inst->log = log;
    inst->log_env = log_env;
    inst->logging_on = logging_on != 0;
    inst->mem_calloc = mem_calloc;
    inst->mem_free = mem_free;
    setup_model(inst);
    init_buf(inst);
    inst->phase = FSI_INSTANTIATED;
    return inst;
}

void fsi_free(fsi_instance *inst)
{
    if (inst) inst->mem_free(inst);
}

int fsi_reset(fsi_instance *inst)
{
    init_buf(inst);
    inst->phase = FSI_INSTANTIATED;
    return FSI_OK;
}

void fsi_set_logging(fsi_instance *inst, int on) { inst->logging_on = on != 0; }

int fsi_check_phase(fsi_instance *inst, const char *function, unsigned allowed_mask)
{
    if (allowed_mask & FSI_IN(inst->phase)) return FSI_OK;
    say(inst, FSI_ERROR, "%s: not allowed in %s", function, phase_name(inst->phase));
    return FSI_ERROR;
}

int fsi_error(fsi_instance *inst, const char *function, const char *what)
{
    say(inst, FSI_ERROR, "%s: %s", function, what);
    return FSI_ERROR;
}

int fsi_setup(fsi_instance *inst, double start_time)
{
    if (fsi_check_phase(inst, "setupExperiment", FSI_IN(FSI_INSTANTIATED)) != FSI_OK)
        return FSI_ERROR;
    if (!isfinite(start_time)) {
        say(inst, FSI_ERROR, "setupExperiment: start time %g s is not finite", start_time);
        return FSI_ERROR;
    }
    inst->buf[B_TIME] = start_time;
    return FSI_OK;
}

int fsi_enter_initialization(fsi_instance *inst)
{
    if (fsi_check_phase(inst, "enterInitializationMode", FSI_IN(FSI_INSTANTIATED)) != FSI_OK)
        return FSI_ERROR;
    inst->phase = FSI_INITIALIZATION;
    return FSI_OK;
}

int fsi_exit_initialization(fsi_instance *inst)
{
    int st, changed;
    if (fsi_check_phase(inst, "exitInitializationMode", FSI_IN(FSI_INITIALIZATION)) != FSI_OK)
        return FSI_ERROR;
    st = check_model(inst, "exitInitializationMode");
    if (st != FSI_OK) return st;
    if (inst->kind == FSI_ME) {
        fsi_update_modes(inst, &changed);
        inst->phase = FSI_EVENT;
    } else {
        inst->phase = FSI_STEP;
    }
    st = ensure_derived(inst, "exitInitializationMode");
    if (st > FSI_WARNING) return st;
    return FSI_OK;
}

int fsi_enter_event_mode(fsi_instance *inst)
{
    if (fsi_check_phase(inst, "enterEventMode",
                        FSI_IN(FSI_CONTINUOUS) | FSI_IN(FSI_EVENT) | FSI_IN(FSI_STEP))
        != FSI_OK)
        return FSI_ERROR;
    inst->phase = FSI_EVENT;
    return FSI_OK;
}

int fsi_enter_continuous_mode(fsi_instance *inst)
{
    if (fsi_check_phase(inst, "enterContinuousTimeMode", FSI_IN(FSI_EVENT)) != FSI_OK)
        return FSI_ERROR;
    inst->phase = FSI_CONTINUOUS;
    return FSI_OK;
}

int fsi_enter_step_mode(fsi_instance *inst)
{
    if (fsi_check_phase(inst, "enterStepMode", FSI_IN(FSI_EVENT) | FSI_IN(FSI_STEP)) != FSI_OK)
        return FSI_ERROR;
    inst->phase = FSI_STEP;
    return FSI_OK;
}

int fsi_terminate(fsi_instance *inst)
{
    if (fsi_check_phase(inst, "terminate",
                        FSI_IN(FSI_STEP) | FSI_IN(FSI_EVENT) | FSI_IN(FSI_CONTINUOUS)
                            | FSI_IN(FSI_FAILED) | FSI_IN(FSI_TERMINATED))
        != FSI_OK)
        return FSI_ERROR;
    inst->phase = FSI_TERMINATED;
    return FSI_OK;
}

double fsi_time(const fsi_instance *inst) { return inst->buf[B_TIME]; }
int fsi_terminated(const fsi_instance *inst) { return inst->buf[B_TERMINATED] != 0.0; }

/* ---------------------------------------------------------------------- variables */

static int vr_class(unsigned vr, int *index)
{
    *index = 0;
    if (vr >= FS_VR_END || !fs_data_names[vr]) return C_NONE;
    if (vr == FS_VR_TIME) return C_TIME;
#define RANGE(start, n, cls)                                   \
    if (vr >= (unsigned)(start) && vr < (unsigned)(start) + (unsigned)(n)) { \
        *index = (int)(vr - (unsigned)(start));                \
        return cls;                                            \
    }
    RANGE(FS_VR_FORCE, NF, C_FORCE)
    RANGE(FS_VR_STATE, NS, C_STATE)
    RANGE(FS_VR_DER, NS, C_DER)
    RANGE(FS_VR_LINK_FORCE, N, C_LINK_FORCE)
    RANGE(FS_VR_MASS, N, C_MASS)
    RANGE(FS_VR_PARAM, FS_NPARAM * NT, C_PARAM)
    RANGE(FS_VR_EVENT, NE, C_EVENT)
#undef RANGE
    if (vr == FS_VR_BASE_MASS) return C_BASE_MASS;
    if (vr == FS_VR_G) return C_G;
    if (vr == FS_VR_OFFLOAD) return C_OFFLOAD;
    if (vr == FS_VR_V_REG) return C_V_REG;
    return C_NONE;
}

static int event_indicators(fsi_instance *inst, double *z)
{
    int k, e = 0;
    for (k = 0; k < NT; ++k) {
        const int sw = fs_law_switch(fs_data_term_type[k]);
        double d, w, a;
        if (sw == FS_SWITCH_NONE) continue;
        link_state(inst->buf + B_STATE, fs_data_term_link[k], &d, &w);
        a = band_width(inst, k);
        z[e++] = (sw == FS_SWITCH_V ? w : d) - a;
        z[e++] = (sw == FS_SWITCH_V ? w : d) + a;
    }
    return e;
}

int fsi_get_real(fsi_instance *inst, unsigned vr, double *value)
{
    int i, st;
    double z[ALEN(NE)];
    switch (vr_class(vr, &i)) {
    case C_TIME: *value = inst->buf[B_TIME]; return FSI_OK;
    case C_FORCE: *value = inst->buf[B_FORCE + i]; return FSI_OK;
    case C_STATE: *value = inst->buf[B_STATE + i]; return FSI_OK;
    case C_MASS: *value = inst->buf[B_MASS + i]; return FSI_OK;
    case C_BASE_MASS: *value = inst->buf[B_BASE_MASS]; return FSI_OK;
    case C_G: *value = inst->buf[B_G]; return FSI_OK;
    case C_OFFLOAD: *value = inst->buf[B_OFFLOAD]; return FSI_OK;
    case C_V_REG: *value = inst->buf[B_V_REG]; return FSI_OK;
    case C_PARAM: *value = inst->buf[B_PARAM + i]; return FSI_OK;
    case C_EVENT:
        event_indicators(inst, z);
        *value = z[i];
        return FSI_OK;
    case C_DER:
    case C_LINK_FORCE:
        st = ensure_derived(inst, "getReal");
        if (st > FSI_WARNING) return st;
        *value = vr_class(vr, &i) == C_DER ? inst->dstate[i] : inst->flink[i];
        return FSI_OK;
    default:
        say(inst, FSI_ERROR, "getReal: unknown value reference %u", vr);
        return FSI_ERROR;
    }
}

static int reject(fsi_instance *inst, unsigned vr, double value, const char *rule)
{
    say(inst, FSI_ERROR, "setReal: %s = %.17g rejected: %s (the value is unchanged)",
        vr_name(vr), value, rule);
    return FSI_ERROR;
}

/* The sign limits of parameter slot `slot` of term k, as setReal's C_PARAM check below
 * applies them; the FMU state checks call it. */
static int param_ok(int k, int slot, double v)
{
    return !(v < 0.0 && fs_law_nonneg(fs_data_term_type[k], slot));
}

int fsi_set_real(fsi_instance *inst, unsigned vr, double value)
{
    int i, cls = vr_class(vr, &i);
    const unsigned before_init = FSI_IN(FSI_INSTANTIATED) | FSI_IN(FSI_INITIALIZATION);
    const unsigned tunable = before_init | FSI_IN(FSI_STEP) | FSI_IN(FSI_EVENT);
    const unsigned input = tunable | FSI_IN(FSI_CONTINUOUS);
    unsigned allowed = 0;
    char where[120];
    if (cls == C_NONE) {
        say(inst, FSI_ERROR, "setReal: unknown value reference %u", vr);
        return FSI_ERROR;
    }
    switch (cls) {
    case C_FORCE: allowed = input; break;
    case C_STATE: case C_V_REG: allowed = before_init; break;
    case C_MASS: case C_BASE_MASS: case C_G: case C_OFFLOAD: case C_PARAM: allowed = tunable;
        break;
    default:
        say(inst, FSI_ERROR, "setReal: %s is computed by the FMU and cannot be set",
            vr_name(vr));
        return FSI_ERROR;
    }
    snprintf(where, sizeof where, "setReal(%s)", vr_name(vr));
    if (fsi_check_phase(inst, where, allowed) != FSI_OK) return FSI_ERROR;
    if (!isfinite(value)) return reject(inst, vr, value, "not a finite number");
    switch (cls) {
    case C_FORCE:
        inst->buf[B_FORCE + i] = value;
        inst->buf[B_DFORCE + i] = 0.0; /* a new value without a derivative is held */
        inst->derived_valid = 0;
        return FSI_OK;
    case C_STATE:
        inst->buf[B_STATE + i] = value;
        inst->derived_valid = 0;
        return FSI_OK;
    case C_MASS:
    case C_BASE_MASS:
        if (!(value > 0.0)) return reject(inst, vr, value, "a mass must be > 0 kg");
        inst->buf[cls == C_MASS ? B_MASS + i : B_BASE_MASS] = value;
        break;
    case C_G:
        inst->buf[B_G] = value;
        break;
    case C_OFFLOAD:
        if (value < 0.0 || value > 1.0)
            return reject(inst, vr, value, "the off-loaded fraction must be within 0..1");
        inst->buf[B_OFFLOAD] = value;
        break;
    case C_V_REG:
        if (value < 0.0) return reject(inst, vr, value, "must be >= 0 m/s");
        inst->buf[B_V_REG] = value;
        break;
    case C_PARAM: {
        if (!param_ok(i / FS_NPARAM, i % FS_NPARAM, value))
            return reject(inst, vr, value, "must be >= 0");
        inst->buf[B_PARAM + i] = value;
        break;
    }
    default:
        break;
    }
    sync_model(inst);
    return FSI_OK;
}

int fsi_set_input_derivative(fsi_instance *inst, unsigned vr, int order, double value)
{
    int i;
    if (vr_class(vr, &i) != C_FORCE) {
        say(inst, FSI_ERROR, "setRealInputDerivatives: %s (value reference %u) is not an input",
            vr_name(vr), vr);
        return FSI_ERROR;
    }
    if (order != 1) {
        say(inst, FSI_ERROR,
            "setRealInputDerivatives: order %d of %s: only first derivatives are used", order,
            vr_name(vr));
        return FSI_ERROR;
    }
    if (!isfinite(value)) return reject(inst, vr, value, "input derivative is not finite");
    inst->buf[B_DFORCE + i] = value;
    return FSI_OK;
}

/* --------------------------------------------------------------- co-simulation */

/* Warn once per link when a table joint under clamp / linear extrapolation leaves the
 * range it was measured over (the law there is the policy's, not a measurement). */
static int warn_range(fsi_instance *inst)
{
    int j, st = FSI_OK;
    for (j = 0; j < N; ++j) {
        const int ti = fs_data_link_table[j];
        const fs_table *t;
        double d, w;
        if (ti < 0 || inst->warned[j]) continue;
        t = &fs_data_tables[ti];
        link_state(inst->buf + B_STATE, j, &d, &w);
        if (d < t->x_lo || d > t->x_hi || w < t->v_lo || w > t->v_hi) {
            inst->warned[j] = 1;
            st = FSI_WARNING;
            say(inst, FSI_WARNING,
                "at t = %.17g s link %d (a table joint) left the range it was measured over "
                "(d = %g m, w = %g m/s; valid d in [%g, %g] m, w in [%g, %g] m/s); its force "
                "follows the %s extrapolation there",
                inst->buf[B_TIME], j + 1, d, w, t->x_lo, t->x_hi, t->v_lo, t->v_hi,
                t->extrap == FS_CLAMP ? "clamp" : "linear");
        }
    }
    return st;
}

void fsi_set_poll(fsi_instance *inst, fsi_poll_fn poll, void *env)
{
    inst->poll = poll;
    inst->poll_env = env;
}

int fsi_returned_early(const fsi_instance *inst) { return inst->early; }

int fsi_do_step(fsi_instance *inst, double t, double h, int *terminated, double *last_time)
{
    double *b = inst->buf, *s = inst->buf + B_STATE;
    const double t0 = b[B_TIME];
    const double tol = 1e-9 * fmax(fmax(fabs(t0), fabs(t)), FS_DATA_STEP);
    long n, k;
    int i, st, result = FSI_OK;
    double hs, nd, stop_at = HUGE_VAL;
    *terminated = fsi_terminated(inst);
    *last_time = t0;
    inst->early = 0;
    if (fsi_check_phase(inst, "doStep", FSI_IN(FSI_STEP)) != FSI_OK) return FSI_ERROR;
    if (*terminated) {
        say(inst, FSI_ERROR, "doStep: the simulation was terminated at t = %.17g s", t0);
        return FSI_ERROR;
    }
    if (!(isfinite(t) && fabs(t - t0) <= tol)) {
        say(inst, FSI_ERROR,
            "doStep: communication point t = %.17g s does not match the model time %.17g s",
            t, t0);
        return FSI_ERROR;
    }
    if (!(isfinite(h) && h >= 0.0)) {
        say(inst, FSI_ERROR, "doStep: communication step %g s must be finite and >= 0", h);
        return FSI_ERROR;
    }
    st = check_model(inst, "doStep");
    if (st != FSI_OK) return st;
    if (h == 0.0) return FSI_OK;
    /* equal sub-steps no longer than the fixed internal step; (long) of a huge quotient is
     * undefined, so the count is checked as a double first */
    nd = ceil(h / FS_DATA_STEP * (1.0 - 1e-12));
    if (!(nd <= FSI_MAX_SUBSTEPS)) {
        say(inst, FSI_ERROR,
            "doStep: communication step %g s needs %g RK4 sub-steps of at most %g s, more "
            "than the limit %g per doStep: use a shorter communication step", h, nd,
            FS_DATA_STEP, FSI_MAX_SUBSTEPS);
        return FSI_ERROR;
    }
    n = (long)nd;
    if (n < 1) n = 1;
    hs = h / (double)n;
    for (k = 0; k < n; ++k) {
        const double ta = (double)k * hs, tb = (k + 1 == n) ? h : (double)(k + 1) * hs;
        for (i = 0; i < NF; ++i) {
            inst->f0[i] = b[B_FORCE + i] + b[B_DFORCE + i] * ta;
            inst->f1[i] = b[B_FORCE + i] + b[B_DFORCE + i] * tb;
        }
        memcpy(inst->save, s, sizeof inst->save);
        st = fs_step(&inst->model, tb - ta, inst->f0, inst->f1, s, inst->work);
        for (i = 0; st == FS_OK && i < NS; ++i)
            if (!isfinite(s[i])) st = FS_NONFINITE;
        if (st != FS_OK) {
            memcpy(s, inst->save, sizeof inst->save);
            b[B_TIME] = t0 + ta;
            inst->derived_valid = 0;
            *last_time = b[B_TIME];
            st = report_core(inst, st, "doStep");
            if (st == FSI_DISCARD) {
                b[B_TERMINATED] = 1.0;
                *terminated = 1;
            } else {
                inst->phase = FSI_FAILED;
            }
            return st;
        }
        b[B_TIME] = t0 + tb;
        if (warn_range(inst) != FSI_OK) result = FSI_WARNING;
        if (k + 1 < n) {
            /* cheap: one comparison per sub-step, the importer asked every FSI_POLL_EVERY */
            if (inst->poll && (k + 1) % FSI_POLL_EVERY == 0 && stop_at == HUGE_VAL) {
                double want = HUGE_VAL;
                if (inst->poll(inst->poll_env, b[B_TIME], &want))
                    stop_at = isfinite(want) ? want : b[B_TIME];
            }
            if (b[B_TIME] >= stop_at) {
                inst->early = 1;
                break;
            }
        }
    }
    /* the input at the end of the step, as the master sees it */
    inst->derived_valid = 0;
    *last_time = b[B_TIME];
    return result;
}

/* --------------------------------------------------------------- model exchange */

int fsi_set_time(fsi_instance *inst, double t)
{
    if (fsi_check_phase(inst, "setTime", FSI_IN(FSI_EVENT) | FSI_IN(FSI_CONTINUOUS)) != FSI_OK)
        return FSI_ERROR;
    if (!isfinite(t)) {
        say(inst, FSI_ERROR, "setTime: time %g s is not finite", t);
        return FSI_ERROR;
    }
    inst->buf[B_TIME] = t;
    return FSI_OK;
}

int fsi_set_states(fsi_instance *inst, const double *x, size_t nx)
{
    size_t i;
    if (fsi_check_phase(inst, "setContinuousStates", FSI_IN(FSI_CONTINUOUS) | FSI_IN(FSI_EVENT))
        != FSI_OK)
        return FSI_ERROR;
    if (nx != (size_t)NS) {
        say(inst, FSI_ERROR, "setContinuousStates: %zu states given, the boom has %d", nx, NS);
        return FSI_ERROR;
    }
    for (i = 0; i < nx; ++i)
        if (!isfinite(x[i])) {
            say(inst, FSI_ERROR, "setContinuousStates: state %s = %g is not finite",
                vr_name(FS_VR_STATE + (unsigned)i), x[i]);
            return FSI_ERROR;
        }
    memcpy(inst->buf + B_STATE, x, NS * sizeof(double));
    inst->derived_valid = 0;
    return FSI_OK;
}

int fsi_get_states(fsi_instance *inst, double *x, size_t nx)
{
    if (nx != (size_t)NS) {
        say(inst, FSI_ERROR, "getContinuousStates: %zu states asked for, the boom has %d", nx, NS);
        return FSI_ERROR;
    }
    memcpy(x, inst->buf + B_STATE, NS * sizeof(double));
    return FSI_OK;
}

int fsi_get_derivatives(fsi_instance *inst, double *dx, size_t nx)
{
    int st;
    if (nx != (size_t)NS) {
        say(inst, FSI_ERROR, "getDerivatives: %zu derivatives asked for, the boom has %d", nx, NS);
        return FSI_ERROR;
    }
    st = check_model(inst, "getDerivatives");
    if (st != FSI_OK) return st;
    st = ensure_derived(inst, "getDerivatives");
    if (st > FSI_WARNING) return st;
    memcpy(dx, inst->dstate, NS * sizeof(double));
    return FSI_OK;
}

int fsi_get_event_indicators(fsi_instance *inst, double *z, size_t nz)
{
    double tmp[ALEN(NE)];
    if (nz != (size_t)NE) {
        say(inst, FSI_ERROR, "getEventIndicators: %zu indicators asked for, the boom has %d", nz,
            NE);
        return FSI_ERROR;
    }
    event_indicators(inst, tmp);
    if (nz) memcpy(z, tmp, nz * sizeof(double));
    return FSI_OK;
}

int fsi_get_nominals(fsi_instance *inst, double *nominal, size_t nx)
{
    if (nx != (size_t)NS) {
        say(inst, FSI_ERROR, "getNominalsOfContinuousStates: %zu asked for, the boom has %d", nx,
            NS);
        return FSI_ERROR;
    }
    memcpy(nominal, fs_data_nominal, NS * sizeof(double));
    return FSI_OK;
}

/* The mode of a value q against the edges -a, +a of a mode band.  At an event the solver
 * stops on an edge (within its root tolerance), on either side of it: there the direction
 * of motion dq/dt decides (the side the state is heading for), otherwise the side. */
static double band_mode(double q, double dq, double a, double eps)
{
    if (fabs(q - a) <= eps) return dq > 0.0 ? 1.0 : 0.0;
    if (fabs(q + a) <= eps) return dq < 0.0 ? -1.0 : 0.0;
    return q > a ? 1.0 : (q < -a ? -1.0 : 0.0);
}

int fsi_update_modes(fsi_instance *inst, int *changed)
{
    int k;
    double rate[NS];
    *changed = 0;
    /* rates of the present (old) modes: continuous across a Coulomb kink, and for a contact
     * the rate of d is w, which does not depend on the modes */
    if (NT == 0) return FSI_OK;
    if (ensure_derived(inst, "update modes") == FSI_OK)
        memcpy(rate, inst->dstate, sizeof rate);
    else
        memset(rate, 0, sizeof rate);
    for (k = 0; k < NT; ++k) {
        const int ty = fs_data_term_type[k], j = fs_data_term_link[k], sw = fs_law_switch(ty);
        double d, w, dd, dw, a, mode;
        if (sw == FS_SWITCH_NONE) continue;
        link_state(inst->buf + B_STATE, j, &d, &w);
        link_state(rate, j, &dd, &dw);
        a = band_width(inst, k);
        if (sw == FS_SWITCH_V)
            mode = band_mode(w, dw, a, 1e-6 * a);
        else
            mode = band_mode(d, w, a, 1e-6 * a + 1e-12 * fs_data_nominal[FS_DATA_BASE_FREE + j]);
        if (mode != inst->buf[B_MODE + k]) {
            say(inst, FSI_OK, "t = %.17g s: link %d %s changes mode %g -> %g", inst->buf[B_TIME],
                fs_data_term_link[k] + 1, fs_law_switch_label(ty), inst->buf[B_MODE + k], mode);
            inst->buf[B_MODE + k] = mode;
            *changed = 1;
        }
    }
    if (*changed) inst->derived_valid = 0;
    return FSI_OK;
}

/* -------------------------------------------------------------------- FMU state */

/* Whether the header of a state is this FMU's (magic, size and token); reads nothing past
 * the header unless it is. */
static int snap_is_ours(const fsi_snap *s)
{
    return s && s->magic == SNAP_MAGIC && s->n_buf == (unsigned)B_LEN
           && strncmp(s->token, FS_DATA_TOKEN, SNAP_TOKEN_LEN) == 0
           && memchr(s->token, '\0', SNAP_TOKEN_LEN) != NULL;
}

static int finite_range(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return i;
    return -1;
}

/* Every field of a state that is set or deserialised: the header, the phase, the flags,
 * and each number against the rules setReal applies to it.  Returns FSI_OK or logs why the
 * state is refused and returns FSI_ERROR. */
static int snap_valid(fsi_instance *inst, const fsi_snap *s, const char *fn)
{
    const double *b;
    int i, k;
    if (!snap_is_ours(s)) {
        say(inst, FSI_ERROR, "%s: not a state of this FMU (its magic number, size or token "
            "%.40s differ)", fn, FS_DATA_TOKEN);
        return FSI_ERROR;
    }
    b = s->buf;
    if (s->phase < FSI_INSTANTIATED || s->phase > FSI_FAILED) {
        say(inst, FSI_ERROR, "%s: state refused: phase %d is not one of 0..%d", fn, s->phase,
            FSI_FAILED);
        return FSI_ERROR;
    }
    if (s->checked != 0 && s->checked != 1) {
        say(inst, FSI_ERROR, "%s: state refused: flag 'checked' = %d", fn, s->checked);
        return FSI_ERROR;
    }
    if (!isfinite(b[B_TIME])) {
        say(inst, FSI_ERROR, "%s: state refused: time %g s is not finite", fn, b[B_TIME]);
        return FSI_ERROR;
    }
    if (b[B_TERMINATED] != 0.0 && b[B_TERMINATED] != 1.0) {
        say(inst, FSI_ERROR, "%s: state refused: terminated flag %g", fn, b[B_TERMINATED]);
        return FSI_ERROR;
    }
    for (i = 0; i < N; ++i)
        if (!(isfinite(b[B_MASS + i]) && b[B_MASS + i] > 0.0)) {
            say(inst, FSI_ERROR, "%s: state refused: %s = %g (a mass must be finite and > 0 kg)",
                fn, vr_name(FS_VR_MASS + (unsigned)i), b[B_MASS + i]);
            return FSI_ERROR;
        }
    if (!isfinite(b[B_BASE_MASS]) || (FS_DATA_BASE_FREE ? !(b[B_BASE_MASS] > 0.0)
                                                        : b[B_BASE_MASS] < 0.0)) {
        say(inst, FSI_ERROR, "%s: state refused: base_mass = %g kg", fn, b[B_BASE_MASS]);
        return FSI_ERROR;
    }
    if (!isfinite(b[B_G]) || !(b[B_OFFLOAD] >= 0.0 && b[B_OFFLOAD] <= 1.0)
        || !(isfinite(b[B_V_REG]) && b[B_V_REG] >= 0.0)) {
        say(inst, FSI_ERROR, "%s: state refused: gravity.g = %g, gravity.offload = %g, "
            "coulomb_v_reg = %g (g finite, offload within 0..1, v_reg finite and >= 0)", fn,
            b[B_G], b[B_OFFLOAD], b[B_V_REG]);
        return FSI_ERROR;
    }
    for (k = 0; k < FS_NPARAM * NT; ++k)
        if (!isfinite(b[B_PARAM + k]) || !param_ok(k / FS_NPARAM, k % FS_NPARAM, b[B_PARAM + k])) {
            say(inst, FSI_ERROR, "%s: state refused: %s = %g is not allowed", fn,
                vr_name(FS_VR_PARAM + (unsigned)k), b[B_PARAM + k]);
            return FSI_ERROR;
        }
    if ((i = finite_range(b + B_STATE, NS)) >= 0) {
        say(inst, FSI_ERROR, "%s: state refused: %s = %g is not finite", fn,
            vr_name(FS_VR_STATE + (unsigned)i), b[B_STATE + i]);
        return FSI_ERROR;
    }
    if ((i = finite_range(b + B_FORCE, 2 * NF)) >= 0) {
        say(inst, FSI_ERROR, "%s: state refused: input %s or its derivative is not finite", fn,
            vr_name(FS_VR_FORCE + (unsigned)(i % (NF > 0 ? NF : 1))));
        return FSI_ERROR;
    }
    for (k = 0; k < NT; ++k) {
        const double m = b[B_MODE + k];
        if (m != -1.0 && m != 0.0 && m != 1.0) {
            say(inst, FSI_ERROR, "%s: state refused: mode %g of term %d is not -1, 0 or 1", fn,
                m, k + 1);
            return FSI_ERROR;
        }
    }
    return FSI_OK;
}

int fsi_get_snapshot(fsi_instance *inst, void **snapshot)
{
    fsi_snap *s = (fsi_snap *)*snapshot;
    if (!s) {
        s = (fsi_snap *)inst->mem_calloc(1, sizeof(fsi_snap));
        if (!s) {
            say(inst, FSI_ERROR, "getFMUstate: out of memory");
            return FSI_ERROR;
        }
    } else if (!snap_is_ours(s)) {
        say(inst, FSI_ERROR, "getFMUstate: the state to overwrite was not made by this FMU");
        return FSI_ERROR;
    }
    s->magic = SNAP_MAGIC;
    s->n_buf = B_LEN;
    memset(s->token, 0, sizeof s->token);
    strncpy(s->token, FS_DATA_TOKEN, SNAP_TOKEN_LEN - 1);
    s->phase = inst->phase;
    s->checked = inst->checked;
    memcpy(s->buf, inst->buf, sizeof s->buf);
    *snapshot = s;
    return FSI_OK;
}

int fsi_set_snapshot(fsi_instance *inst, const void *snapshot)
{
    const fsi_snap *s = (const fsi_snap *)snapshot;
    if (snap_valid(inst, s, "setFMUstate") != FSI_OK) return FSI_ERROR;
    memcpy(inst->buf, s->buf, sizeof inst->buf);
    sync_model(inst); /* also clears 'checked': the parameters are checked again before use */
    inst->phase = s->phase;
    return FSI_OK;
}

int fsi_free_snapshot(fsi_instance *inst, void **snapshot)
{
    if (snapshot && *snapshot) {
        fsi_snap *s = (fsi_snap *)*snapshot;
        if (!snap_is_ours(s)) {
            say(inst, FSI_ERROR, "freeFMUstate: not a state of this FMU (not freed)");
            return FSI_ERROR;
        }
        s->magic = 0; /* a stale copy of the pointer no longer passes for a state */
        inst->mem_free(s);
        *snapshot = NULL;
    }
    return FSI_OK;
}

size_t fsi_snapshot_size(const fsi_instance *inst)
{
    (void)inst;
    return sizeof(fsi_snap);
}

int fsi_serialize(fsi_instance *inst, const void *snapshot, char *bytes, size_t size)
{
    const fsi_snap *s = (const fsi_snap *)snapshot;
    if (!bytes || size < sizeof(fsi_snap)) {
        say(inst, FSI_ERROR, "serializeFMUstate: the buffer holds %zu bytes, a state has %zu",
            size, sizeof(fsi_snap));
        return FSI_ERROR;
    }
    if (snap_valid(inst, s, "serializeFMUstate") != FSI_OK) return FSI_ERROR;
    memcpy(bytes, s, sizeof(fsi_snap));
    return FSI_OK;
}

int fsi_deserialize(fsi_instance *inst, const char *bytes, size_t size, void **snapshot)
{
    fsi_snap tmp;
    if (!bytes || size != sizeof(fsi_snap)) {
        say(inst, FSI_ERROR, "deSerializeFMUstate: %zu bytes given, a state has %zu", size,
            sizeof(fsi_snap));
        return FSI_ERROR;
    }
    memcpy(&tmp, bytes, sizeof tmp);
    if (snap_valid(inst, &tmp, "deSerializeFMUstate") != FSI_OK) return FSI_ERROR;
    if (*snapshot && !snap_is_ours((const fsi_snap *)*snapshot)) {
        say(inst, FSI_ERROR, "deSerializeFMUstate: the state to overwrite was not made by this "
            "FMU");
        return FSI_ERROR;
    }
    if (!*snapshot) {
        *snapshot = inst->mem_calloc(1, sizeof(fsi_snap));
        if (!*snapshot) {
            say(inst, FSI_ERROR, "deSerializeFMUstate: out of memory");
            return FSI_ERROR;
        }
    }
    memcpy(*snapshot, &tmp, sizeof tmp);
    return FSI_OK;
}
