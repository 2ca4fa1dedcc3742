/*
 * boom_core.h -- the hand-written physics core of a lumped boom (the paper's Fig. 1).
 *
 * Shared, not duplicated: structure/ loads it through ctypes for its compiled
 * simulation path, and export/ wraps the same files in FMI 2.0 / 3.0 FMUs.
 * The boom is *data* (see fs_model); no boom-specific C is generated except a data
 * header of arrays that export/ writes.  Physics only here; FMI plumbing elsewhere.
 *
 * Model (SI units throughout)
 * ---------------------------
 * Nodes i = 1..N with masses mass[i-1] [kg].  A free base is node 0 with base_mass
 * [kg]; a fixed base is x_0 = v_0 = 0.  Link j = 1..N joins node j-1 to node j; its
 * state is the relative motion  d_j = x_j - x_{j-1},  w_j = v_j - v_{j-1},  and it
 * carries the force  f_j = sum of its terms (d_j, w_j) + its table (d_j, w_j)  [N],
 * the joint law's restoring force (rig: m a = F - f(x, v)): f_j acts -f_j on node j
 * and +f_j on node j-1.  Every node i >= 1 also carries  mass * g_eff  (gravity along
 * the boom axis reduced by the off-loading suspension, g_eff = g (1 - offload)) and an
 * external force (FMU input force[i]).  A free base carries g_eff too, and an external
 * force of its own (FMU input force[0], e.g. a spacecraft's thruster or actuator).
 *
 * State vector (n_state = 2 * n_dof + n_z, n_dof = N + base_free):
 *     [x_0 (free base only), x_1 .. x_N, v_0 (free base only), v_1 .. v_N, z]
 * z holds the internal states of the laws with memory (fs_law_nstate of each term, in the
 * order of the terms; n_z = 0 without them), integrated by the same RK4 with their rates
 * from fs_term_force.
 * External forces f_ext[n_dof] [N], in the same order as the positions:
 *     [f_0 (free base only), f_1 .. f_N]
 * so node i's force is f_ext[base_free + i - 1]; with a fixed base f_ext has N entries.
 *
 * Term types, their parameters and their forces are the registered joint laws
 * (joints.laws): fs_laws.h, generated from that registry, defines enum fs_term_type,
 * FS_NPARAM (parameter slots per term, in the order of each law's PARAMS) and
 * fs_term_force.  Term k of link j adds fs_term_force(term_type[k], params, d_j, w_j).
 * Tables: bilinear interpolation over cell centres xc[nx], vc[nv] of f[nx*nv]
 * (row-major, f[i*nv + j] at xc[i], vc[j]); outside [x_lo, x_hi] x [v_lo, v_hi]
 * per extrap: FS_CLAMP, FS_LINEAR_EXTRAP, FS_ERROR (status FS_OUT_OF_RANGE).
 *
 * Integration: classical fixed-step RK4; the external force is interpolated linearly
 * between f_ext0 (start of step) and f_ext1 (end of step); pass the same array twice
 * for a zero-order hold.  Non-smooth laws are integrated as they are (accuracy shown
 * by a convergence study in the tests).
 */
#ifndef FS_BOOM_CORE_H
#define FS_BOOM_CORE_H

#include <stddef.h>

#include "fs_laws.h"

enum fs_extrap { FS_CLAMP = 0, FS_LINEAR_EXTRAP = 1, FS_ERROR = 2 };
enum fs_status {
    FS_OK = 0,            /* all well */
    FS_OUT_OF_RANGE = 1,  /* a link state left a table's range under FS_ERROR */
    FS_NONFINITE = 2,     /* a non-finite state, input or force appeared */
    FS_BAD_MODEL = 3,     /* a parameter is invalid (see fs_check) */
    FS_NO_MEMORY = 4      /* fs_run could not allocate its work space */
};

typedef struct {
    int nx, nv;
    const double *xc, *vc, *f;   /* centres and forces, see above */
    double x_lo, x_hi, v_lo, v_hi;
    int extrap;                  /* enum fs_extrap */
} fs_table;

typedef struct {
    int n_nodes;          /* N >= 1 */
    int base_free;        /* 0: fixed base, 1: free base of base_mass */
    double base_mass;     /* [kg], used when base_free */
    double g_eff;         /* [m/s^2] g * (1 - offload) along the boom axis */
    double *mass;         /* [N] node masses [kg] (tunable) */
    int n_terms;
    const int *term_link; /* [n_terms] link index 0..N-1 (link j+1 in the text) */
    const int *term_type; /* [n_terms] enum fs_term_type */
    double *term_param;   /* [n_terms * FS_NPARAM] (tunable) */
    int n_tables;
    const fs_table *tables;
    const int *link_table;/* [N] table index or -1 */
    const double *term_mode; /* [n_terms] pieces of a Model Exchange mode (-1, 0, 1) of the
                              * switching laws, or NULL: every law decides from the state */
    double mode_reg;      /* [m/s] under modes, the band of an ideal velocity step */
} fs_model;

/* Number of state variables, 2 * (N + base_free) + internal states of the memory laws. */
int fs_n_state(const fs_model *m);

/* Validate parameters; on failure writes a message naming the parameter into msg. */
int fs_check(const fs_model *m, char *msg, size_t msg_len);

/* Link forces f_link[N] at a state; returns an fs_status. */
int fs_link_forces(const fs_model *m, const double *state, double *f_link);

/* State derivative dstate[n_state] for external forces f_ext[n_dof] (a free base's first);
 * f_link[N] may be NULL. */
int fs_derivatives(const fs_model *m, const double *state, const double *f_ext,
                   double *dstate, double *f_link);

/* One RK4 step of size h [s], in place; f_ext0, f_ext1 [n_dof] as for fs_derivatives;
 * work holds at least 5 * n_state doubles. */
int fs_step(const fs_model *m, double h, const double *f_ext0, const double *f_ext1,
            double *state, double *work);

/*
 * Extensions (energy balance and a multi-step driver; the functions above are unchanged).
 *
 * Energy accumulators (n_energy = 2 + 3 N), integrated in the same RK4 as the state:
 *     [W_ext, W_grav, D_1 .. D_N, T_1 .. T_N, M_1 .. M_N]          [J]
 *     W_ext  = int sum_i f_ext_i v_i dt      work of the external forces (on a free base too)
 *     W_grav = int g_eff sum_i m_i v_i dt    work of gravity (free base included)
 *     D_j    = int f_diss_j w_j dt           dissipative surface terms of link j:
 *                                            c of linear and deadband, fc, c2
 *     T_j    = int f_table_j w_j dt          table of link j (total only)
 *     M_j    = int dU/dt dt                  energy stored in link j's memory laws
 * A law with memory books its stored power dU/dt = sum dU/dz_i dz_i (fs_term_power) in M_j
 * and the rest of its power, f w - dU/dt (its hysteretic dissipation), in D_j.
 * The energy stored in the conservative surface terms (k of linear and deadband, k3, k2,
 * f0) is not accumulated: it is the potential U_j(d_j) of the state, evaluated at the
 * outputs (structure.simulate.energy), so that
 *     W_ext + W_grav = KE(t) - KE(0) + sum_j (U_j(t) - U_j(0) + M_j + D_j + T_j)
 * up to the integration error (the kinetic energy KE comes from the state too).
 * A state's rate is not changed by accumulating energy: with and without energy the
 * trajectory is bit for bit the same.
 */

/* Number of energy accumulators, 2 + 3 N. */
int fs_n_energy(const fs_model *m);

/* State derivative and energy rates erate[n_energy] for f_ext[n_dof]; f_link[N] may be NULL. */
int fs_energy_rates(const fs_model *m, const double *state, const double *f_ext,
                    double *dstate, double *erate, double *f_link);

/* One RK4 step of state and energy together; work holds at least 5 * n_state + 2 * n_energy
 * doubles.  On failure state and energy are left as they were. */
int fs_step_energy(const fs_model *m, double h, const double *f_ext0, const double *f_ext1,
                   double *state, double *energy, double *work);

/* Run n_steps RK4 steps of size h [s] in one call.
 *   driven[n_driven]       node indices 0..N-1 that carry external forces (others: none);
 *                          -1 is a free base (e.g. the support of a fixture in 1 g, or an
 *                          actuator's push); n_driven <= n_dof
 *   f_drv[(n_steps + 1) * n_driven]  their forces [N] at the step boundaries t_k = k h,
 *                          row k = time; interpolated linearly across each step
 *   out_every              write an output every out_every steps (n_steps a multiple of it)
 *   state[n_state]         in: initial state; out: state after the last completed step
 *   energy[n_energy]       in/out accumulators, or NULL to skip the energy balance
 *   out_state[n_out * n_state], out_flink[n_out * N], out_energy[n_out * n_energy] (NULL
 *                          when energy is NULL): outputs at steps 0, out_every, 2 out_every..,
 *                          n_out = n_steps / out_every + 1; out_flink holds the link forces
 *   n_done                 completed steps; outputs 0 .. floor(n_done / out_every) are
 *                          valid (-1: the initial state already failed, none valid)
 *   fail_link              the link (0..N-1) whose law failed, or -1
 * Returns an fs_status.  Without memory laws and modes the steps run fused (the terms in
 * batches of one law, each law's code inlined in its loop; the checks at each output, a
 * failed one replayed by the checked fs_step): the numbers are fs_step's, bit for bit. */
int fs_run(const fs_model *m, double h, long n_steps, int n_driven, const int *driven,
           const double *f_drv, long out_every, double *state, double *energy,
           double *out_state, double *out_flink, double *out_energy, long *n_done,
           int *fail_link);

#endif
