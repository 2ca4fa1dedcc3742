/*
 * fs_instance.h -- one running boom behind the FMI 2.0 / 3.0 wrappers (FMI-agnostic).
 *
 * The physics is boom_core.c (shared with structure/'s compiled path); the boom itself
 * is the generated data header boom_data.h; this layer holds what an FMU instance
 * needs around them: the tunable parameters and inputs, the state, the value-reference
 * map, parameter checks, co-simulation sub-stepping, the Model Exchange modes and event
 * indicators, FMU state snapshots, and messages for the FMI logger.  The wrappers
 * (fmi2_wrapper.c, fmi3_wrapper.c) only translate the FMI calls.
 *
 * Statuses are numbered as fmi2Status / fmi3Status (OK, Warning, Discard, Error, Fatal).
 *
 * Model Exchange (see fsi_me_model in fs_instance.c): between events the solver sees a
 * smooth right-hand side.  Every non-smooth term is replaced by the smooth term of its
 * current mode, and the modes change only at events located by the event indicators:
 *     coulomb  fc, v_s:  modes w > v_s (f = fc), |w| <= v_s (f = fc w / v_s), w < -v_s (-fc);
 *                         indicators w - v_s, w + v_s
 *     deadband gap k c:  modes d > gap (k (d - gap) + c w), |d| <= gap (0), d < -gap;
 *                         indicators d - gap, d + gap
 * where v_s is the term's v_slip, or the documented regularisation v_reg (parameter
 * "coulomb_v_reg") when v_slip = 0: an ideal Coulomb step would make an external solver
 * chatter at every stick.  Tables are continuous (bilinear) and need no events.
 */
#ifndef FS_INSTANCE_H
#define FS_INSTANCE_H

#include <math.h>   /* before the hidden-visibility block: fs_laws.h uses it */
#include <stddef.h>

/* Everything below is internal to the FMU's shared library, whatever the build flags: on
 * ELF the most restrictive visibility of a symbol wins at link time, so declaring the core's
 * and this layer's functions hidden here keeps them out of the exported symbols even when a
 * tool (fmpy compile) rebuilds without -fvisibility=hidden.  Only fmi2* / fmi3* remain. */
#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility push(hidden)
#endif

#include "boom_core.h"

enum fsi_status { FSI_OK = 0, FSI_WARNING = 1, FSI_DISCARD = 2, FSI_ERROR = 3, FSI_FATAL = 4 };
enum fsi_kind { FSI_CS = 0, FSI_ME = 1 };
enum fsi_phase {
    FSI_INSTANTIATED = 0, FSI_INITIALIZATION = 1, FSI_STEP = 2, FSI_EVENT = 3,
    FSI_CONTINUOUS = 4, FSI_TERMINATED = 5, FSI_FAILED = 6
};

/* Logger: status as fmi2Status / fmi3Status, category one of the declared LogCategories. */
typedef void (*fsi_log_fn)(void *env, const char *instance_name, int status,
                           const char *category, const char *message);
typedef void *(*fsi_calloc_fn)(size_t n, size_t size);
typedef void (*fsi_free_fn)(void *p);

typedef struct fsi_instance fsi_instance;

/* Data of the generated header: sizes, model identifier and token. */
int fsi_n_state(void);
int fsi_n_event(void);
int fsi_n_nodes(void);
const char *fsi_token(void);

/* Instantiate; NULL on failure (after logging through log when given).  mem_calloc and
 * mem_free may be NULL (then calloc / free).  token must equal the FMU's token. */
fsi_instance *fsi_new(const char *name, int kind, const char *token, fsi_log_fn log,
                      void *log_env, int logging_on, fsi_calloc_fn mem_calloc,
                      fsi_free_fn mem_free);
void fsi_free(fsi_instance *inst);
int fsi_reset(fsi_instance *inst);
void fsi_set_logging(fsi_instance *inst, int on);
int fsi_kind(const fsi_instance *inst);

/* Live handles: a registry of the wrappers' instance pointers, so that a call with a freed
 * or foreign pointer (fmi2FreeInstance twice, a call after free) is refused without touching
 * its memory.  At most FSI_MAX_LIVE instances of one FMU live at a time. */
#define FSI_MAX_LIVE 4096
int fsi_handle_add(void *handle);          /* 1, or 0 when the table is full */
int fsi_handle_live(const void *handle);   /* 1 when handle was added and not removed */
int fsi_handle_remove(void *handle);       /* 1 when handle was live (it is removed) */

/* Co-simulation sub-steps: a communication step is cut into n equal RK4 sub-steps no longer
 * than the fixed internal step; a step that needs more than FSI_MAX_SUBSTEPS of them (or is
 * not finite) is refused with Error rather than integrated with a longer, unstable step. */
#define FSI_MAX_SUBSTEPS 1e9

/* Phases. */
int fsi_setup(fsi_instance *inst, double start_time);
int fsi_enter_initialization(fsi_instance *inst);
int fsi_exit_initialization(fsi_instance *inst);
int fsi_enter_event_mode(fsi_instance *inst);
int fsi_enter_continuous_mode(fsi_instance *inst);
int fsi_enter_step_mode(fsi_instance *inst);
int fsi_terminate(fsi_instance *inst);

/* Variables (every declared variable is a float64 scalar). */
int fsi_get_real(fsi_instance *inst, unsigned vr, double *value);
int fsi_set_real(fsi_instance *inst, unsigned vr, double value);
/* Input derivative (co-simulation, FMI 2 canInterpolateInputs): order 1 only. */
int fsi_set_input_derivative(fsi_instance *inst, unsigned vr, int order, double value);
int fsi_check_phase(fsi_instance *inst, const char *function, unsigned allowed_mask);
/* Report a call that names an unknown value reference or a variable type with no variables. */
int fsi_error(fsi_instance *inst, const char *function, const char *what);

/* Co-simulation.  A poll function, when set, is called every FSI_POLL_EVERY sub-steps of a
 * doStep with the time reached; returning nonzero (with *stop_at, the time the importer
 * wants the step to end at) ends the step early at the first sub-step boundary at or after
 * *stop_at, with fsi_returned_early() true and the time reached as the last time.  This is
 * how an FMI 3.0 importer interrupts a long doStep (intermediateUpdate, earlyReturn). */
#define FSI_POLL_EVERY 4096
typedef int (*fsi_poll_fn)(void *env, double t, double *stop_at);
void fsi_set_poll(fsi_instance *inst, fsi_poll_fn poll, void *env);
int fsi_returned_early(const fsi_instance *inst);
int fsi_do_step(fsi_instance *inst, double t, double h, int *terminated, double *last_time);
double fsi_time(const fsi_instance *inst);
int fsi_terminated(const fsi_instance *inst);

/* Model Exchange. */
int fsi_set_time(fsi_instance *inst, double t);
int fsi_set_states(fsi_instance *inst, const double *x, size_t nx);
int fsi_get_states(fsi_instance *inst, double *x, size_t nx);
int fsi_get_derivatives(fsi_instance *inst, double *dx, size_t nx);
int fsi_get_event_indicators(fsi_instance *inst, double *z, size_t nz);
int fsi_get_nominals(fsi_instance *inst, double *nominal, size_t nx);
/* Event iteration: modes from the present state; *changed is set when any mode changed. */
int fsi_update_modes(fsi_instance *inst, int *changed);

/* FMU state: an opaque snapshot (get, set, free, and a byte serialisation). */
int fsi_get_snapshot(fsi_instance *inst, void **snapshot);
int fsi_set_snapshot(fsi_instance *inst, const void *snapshot);
int fsi_free_snapshot(fsi_instance *inst, void **snapshot);
size_t fsi_snapshot_size(const fsi_instance *inst);
int fsi_serialize(fsi_instance *inst, const void *snapshot, char *bytes, size_t size);
int fsi_deserialize(fsi_instance *inst, const char *bytes, size_t size, void **snapshot);

/* Phase bits for fsi_check_phase. */
#define FSI_IN(p) (1u << (p))

#if defined(__GNUC__) && !defined(_WIN32)
#pragma GCC visibility pop
#endif

#endif
