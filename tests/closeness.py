"""Tolerances of the physics tests, in one place, each with the reason it is what it is.

Sections are added per topic; a test imports its constants from here.
"""

from joints.identify.accuracy import TARGETS as _TARGETS

# --- identification on the virtual rig --------------------------------------------------------
# The product's stated accuracy (joints.identify.accuracy) for rig records set up like the
# paper's (noise 0.5 % of each channel's RMS, delays up to 0.5 ms corrected from a
# calibration record, drift present), drive at or below resonance.  The paper reached 1.5-4 %.
IDENT_K_REL = _TARGETS["linear.k"]        # linear stiffness k
IDENT_C_REL = _TARGETS["linear.c"]        # viscous damping c
IDENT_FC_REL = _TARGETS["coulomb#1.fc"]   # Coulomb level fc
IDENT_K3_REL = _TARGETS["cubic.k3"]       # cubic stiffness k3
IDENT_GAP_REL = _TARGETS["deadband.gap"]  # deadband gap
IDENT_KCONTACT_REL = _TARGETS["deadband.k"]  # deadband contact stiffness

# --- candidate effects and the discrepancy workflow (issue 6) ----------------------------
# Synthetic residuals built from joints.laws.terms with 0.5 % white noise on the force: a linear
# least-squares fit recovers a parameter to ~noise / (signal * sqrt(n_eff)) ~ 1e-4; the
# nonlinear ones (gap, v_slip, Maxwell tau) are searched on a grid and refined by a bounded
# scalar search to ~1e-3 of their bracket, so 1 % holds for all with a wide margin.
EFFECT_PARAM_REL = 0.01
# a deadband's contact damping c acts only in contact and is small beside the contact
# spring: its standard error there is ~1.6 % (sigma_f / (rms(v in contact) sqrt(n))), 3 sigma
EFFECT_CONTACT_C_REL = 0.05
# Maxwell element: its state starts relaxed, and tau is found on a held-out search (the
# start-up transient and the search tolerance), 3 %.
EFFECT_MAXWELL_REL = 0.03
# exact step of the Maxwell state for a velocity linear in time: rounding only
MAXWELL_EXACT_REL = 1e-9
# a residual that is pure white noise: the share the cell means explain is the noise of the
# means corrected away; it stays below a few percent
RESIDUAL_NOISE_EXPLAINED_MAX = 0.05
# the discovery acceptance (issue 6 "done when"): gap after at most half the gap before
DISCOVER_GAP_RATIO_MAX = 0.5
# the named effect's refitted parameters on virtual-rig/boom records with 0.5 % noise on
# every channel: the refit is the identification of the foundation issue on a shorter
# record (16 s) without a calibration chain; its targets (3 % fc, k3; 5 % gap, contact k)
# with room for the shorter record
DISCOVER_PARAM_REL = 0.05
# the Maxwell element's series stiffness named from a broadband test (its relaxation time
# sits inside the band, so the stiffness is identified, if loosely)
DISCOVER_MAXWELL_K_REL = 0.1
# the Jenkins element discover adds, fitted along the path on a 16 s rig record with 0.5 %
# noise on every channel and no calibration chain (measured within 2.7 % of k and 1 % of fs on
# three seeds and two parameter sets)
DISCOVER_JENKINS_REL = 0.05
# a memory effect discover adds must cut the gap at least fivefold (measured on the dashpot
# rig: 1.947 -> 0.0055)
DISCOVER_MEMORY_GAP_RATIO_MAX = 0.2
# Silverbox: simulated output at every level not used for fitting within 5 % NRMS (issue 6)
SILVERBOX_NRMS_MAX = 0.05

# --- force-state maps and fitting (joints.identify: fsmap, fit, select) ------------------------
# Cell statistics by bincount versus a per-cell loop: the same sums in another order, so they
# agree to rounding (1e-15 per operation, a few thousand samples per cell).
FSMAP_STAT_REL = 1e-10
# A noise-free record of a law in the fitted family is reproduced to rounding of the normal
# equations (condition number squared ~ 1e4 times 1e-16).
FIT_EXACT_REL = 1e-8
# Recovered within this many reported standard errors (a 4-sigma miss is a 6e-5 event).
FIT_SIGMAS = 4.0
# The reported standard error against the scatter over seeds: with 40 seeds the sample
# standard deviation itself scatters by 1/sqrt(2*40) = 11 %; the batch-means estimate over
# 20 blocks by another ~16 %; allow a factor 1.6 either way.
FIT_STD_RATIO = 1.6
# The fit's full-Hessian covariance against one built by differencing the model's Jacobian at
# steps of 1e-2 standard error: the fit's curvature in a nonlinear parameter is a central
# difference with a step of 1e-3 of the stroke (a few um for a gap, about the x noise that
# rounds the corner), whose truncation error ~ (h / sigma)^2 / 12 can reach ~2 % of the
# curvature term; measured 0.3 % on the gap's standard error and 0.1 % on the linear k
# (Gauss-Newton's: 54 % and 34 % off).
FIT_HESSIAN_REL = 0.03
# Errors in variables: the attenuation k_est = k / (1 + s^2/var(x)) holds to first order in
# s^2/var(x); at 20 % noise the next order and the sample scatter leave ~1 %.
FIT_EIV_REL = 0.01

# --- boom statics, linearization and modes (structure.statics, .linear, .modes; issue 4) ----
# The static state of each link is a bracketed root polished by Newton: the law's force at the
# reported state equals the load to rounding of the law's evaluation (|P| ~ 10..100 N).
STATICS_RESIDUAL_REL = 1e-10
# Closed-form static states (d = P / k) against the root finder: rounding only.
STATICS_CLOSED_REL = 1e-12
# Eigenvalues of the state-space matrix versus another solver / a closed form: a backward-stable
# eigensolver on matrices of condition ~1e3 leaves ~1e-13 relative.
MODES_REL = 1e-9
# Shapes compared after normalisation (largest component +1).
MODES_SHAPE_ABS = 1e-9
# The amplitude-dependent (secant) modes are a fixed point iterated to 1e-10 in frequency, on
# secants that joints.linearize.linearization integrates to ~1e-11.
SECANT_MODE_REL = 1e-8

# --- time integration (structure.simulate: integrate, compiled, energy) ------------------------
# A linear boom against its matrix-exponential solution: the requested rtol is met by the
# step halving (Richardson, order 4); the true error may exceed the estimate by the estimate's
# own error, O(h) relative to it: allow 1.5 x the request.
SIM_EXPM_RTOL = 1e-6
SIM_EXPM_OVER = 1.5
# Compiled and reference paths: the same operations in the same order, bar libm's pow and the
# order of two dot products, so they agree to rounding amplified by the response's growth.
SIM_PATHS_REL = 1e-8
# Coulomb free decay (m = 1 kg, k = 1e4 N/m, fc = 10 N, 2000 steps per period): each half
# cycle loses 2 fc / k = 2 mm; the one step per half cycle that straddles the velocity
# reversal is only O(h^2) accurate (measured: peaks within 2.2e-7 of the loss at this step).
COULOMB_LOSS_REL = 1e-5
# Non-smooth laws (Coulomb steps, deadband contacts, table cells): the fixed-step scheme's
# observed order (least-squares slope of log error over log step, h = 5e-4 .. 1.6e-5 s) is
# ~1.0; require >= 0.8, and the error at h = 1.25e-4 s below 2e-3 of the response's range.
NONSMOOTH_ORDER_MIN = 0.8
NONSMOOTH_ERR_AT_H = 2e-3
# The compiled and reference paths on a non-smooth boom: they may switch a friction sign a step
# apart, so their difference is bounded by the scheme's own error at that step (Richardson
# estimate of order 1), with a factor 2 for the estimate's scatter.
NONSMOOTH_PATHS_FACTOR = 2.0
# Energy balance on smooth laws: W_in = KE + joint work closes to 1e-6 of the input work.
ENERGY_SMOOTH_REL = 1e-6
# Integrated stored work against the closed-form potential change of the conservative terms.
ENERGY_POTENTIAL_REL = 1e-6
# Energy balance on non-smooth laws.  A Coulomb step (v_slip = 0) that sticks chatters: its
# relative velocity flips by ~h fc / mu every step (mu the reduced mass of the link's two
# nodes) and the scheme books a spurious dissipation at the rate ~0.31 h fc^2 / mu (measured
# 0.311 on a stuck joint for m = 1..4 kg, fc = 2..8 N, h = 2.5e-5..1e-4 s, t = 0.5..1 s, after
# a start-up transient).  The stated bound over a run of length T:
#     max_t |residual(t)| <= 0.4 h T sum_j fc_j^2 / mu_j  +  0.05 (h / 1 s) energy scale,
# the second part for contacts, microslip ramps and table cells (measured <= 0.005).
ENERGY_STICK_COEF = 0.4
ENERGY_SWITCH_PER_STEP = 0.05

# --- linearization (joints.linearize, joints.laws.passivity) -----------------------------------
# Secant against the closed forms (cubic, Coulomb, deadband, quadratic damping, microslip).
# The issue asks for 1e-6; the break-point-aware Gauss-Legendre quadrature is converged to
# 1e-11 of integral |f - f(x0, 0)|, which is at most ~100 times the first harmonic in these
# cases, so 1e-9 still fails on any real error in the integrand or the break points.
LIN_SECANT_CLOSED_REL = 1e-9
# describing function of a law with memory by its states integrated cycle after cycle
# (joints.laws.memory.describing_function, RK4 with 4000 steps per cycle) against its closed
# form: Maxwell is smooth (RK4 error ~1e-12); the slider of Jenkins and Iwan switches inside
# a step, first order there: the first harmonic is off by ~(slope) h ~ 2e-4 of k, so 1e-3
# of the loading slope
MEMORY_DF_REL = 1e-3
# the stored work booked by RK4 (stages of z dz / k) against U(z) at the outputs: to round-off
# on smooth laws; a slider's rate jumps inside the step where it starts to slip, so each
# onset leaves O(h^2) there: measured 1.1e-5 of the work in for the 20 Iwan elements at
# h = 2e-4 s over 1 s at 8 Hz, 5e-5 leaves room
MEMORY_STORED_SLIP_REL = 5e-5
# Tangent against central finite differences with step h = 1e-6 of the state scale: truncation
# h^2 |f'''| / 6 over |f'| and rounding eps |f| / h are both below 1e-8 for these laws.
LIN_FD_REL = 1e-7
# A linear law: tangent is exact (a sum of constants); the secant of k x + c v is the
# quadrature of trigonometric polynomials, exact to rounding of ~1e3 nodes.
LIN_LINEAR_REL = 1e-10
# Odd laws about +x0 and -x0: the two quadratures see mirrored break points, equal to rounding.
LIN_ODD_REL = 1e-10
# Uncertainty propagated from independent parameter std, against the same sum done by hand:
# the finite-difference steps only meet rounding (the tangent is linear in the parameters).
LIN_PROP_REL = 1e-6
# Table-from-surface versus surface: the tests derive the grid-resolution bound; this is only
# the rounding slack added to it (normal equations of the 3 x 3 fit, condition ~1e2).
LIN_TABLE_ROUND_REL = 1e-8
# Reported table uncertainty against the scatter over 400 noisy tables: the sample std of 400
# draws scatters by 1/sqrt(800) = 3.5 %; allow 4 of those.
LIN_TABLE_STD_RATIO = 0.14
# Static states: Brent's method to xtol 1e-15 m on laws with |f| ~ 10 N: the force at the
# state equals the load to ~1e-12 relative.
LIN_STATIC_REL = 1e-10

# --- derived channels and drift (joints.measure.channels; issue 2, records) ----------------------
# Zero phase: the interior stencils are exactly odd/even, so the phase of a derived sine is
# zero to rounding of a least-squares phase fit over ~2e4 samples.
CHAN_DERIV_PHASE_RAD = 1e-9
# Savitzky-Golay stencils reproduce polynomials up to their order exactly, ends included;
# rounding of the Legendre normal equations of wide windows (up to ~1e3 samples) stays below.
CHAN_POLY_EXACT_REL = 1e-7
# FFT derivative / integral of a whole-period multisine: rounding of a 4096-point FFT.
CHAN_PERIODIC_REL = 1e-9
# Spectral integral of a 20 Hz sine (5 kHz, 60 and 200 cycles, f_low = 5 Hz), farther than
# 1 / f_low from the ends: measured 2.1e-4 (velocity) and 1.4e-3 (displacement) of the
# amplitude, the leakage of the end taper through the high-pass; bounds 2.5x that.
CHAN_INT_V_REL = 5e-4
CHAN_INT_X_REL = 3.5e-3
# The same with a drift of 1 % of the amplitude (offset, slope, 0.3 s exponential warm-up):
# measured 1.4e-3 and 4.6e-3; the warm-up is not a polynomial and leaks past the high-pass.
CHAN_INT_DRIFT_V_REL = 3e-3
CHAN_INT_DRIFT_X_REL = 1e-2
# Accelerometer drift (offset + slope + 4 s warm-up, up to 1.7 % of the amplitude of a) on an
# 11 Hz record, 0.5 % noise on every channel: drift error measured 0.14 % of the amplitude of a
# at the record ends (x reference), 0.063 % beyond 2 s from them (the noise of a through the
# 2.75 Hz low-pass and the warm-up's curvature); bounds about 2x.
CHAN_DRIFT_EDGE_REL = 3e-3
CHAN_DRIFT_INSIDE_REL = 1.2e-3
# Low-pass at a length with a large prime factor, mirror-padded to a fast length, against the
# transform at the record's own length (ramped 5 Hz sine, 1 % noise, f_cut 1.25 and 20 Hz):
# the two end extensions differ beyond the kept mirror of 2 / f_cut, which the kernel's tail
# still reaches: measured 1.7e-4 of the amplitude within 2 / f_cut of the ends and 3.4e-5
# beyond; bounds about 3x.  float32 transforms add ~1e-7.
CHAN_LOWPASS_PAD_EDGE_REL = 5e-4
CHAN_LOWPASS_PAD_INSIDE_REL = 1e-4
# Held-out sums of squares from block Gram sums against refitting each fold on its samples:
# the same normal equations, rounded differently (sums of 1e4 samples, condition < 1e4).
HELDOUT_REFIT_REL = 1e-9

# --- FMU export and co-simulation (issue 5) --------------------------------------------------
# Co-Simulation runs fs_step of the shared core at the same step and input as structure.simulate.integrate:
# the two differ only by the rounding of the sub-step length (h = H / n) -- observed ~1e-14.
FMU_CS_REL = 1e-8
# Model Exchange by CVode (rtol 1e-12) against simulate's RK4 at dt = 1e-4 on smooth laws: the
# RK4 error there is 3e-11 of the response; CVode's error dominates across the bilinear table's
# kinks (observed 1.1e-8 at rtol 1e-11, 2.7e-10 at rtol 1e-12).
FMU_ME_SMOOTH_REL = 1e-8
# Non-smooth laws (microslip Coulomb ramps, deadband contacts): ME locates every mode change as
# an event, RK4 steps over them with a global error of order ~1; observed 6.3e-4 at dt = 4e-4
# and 5.7e-5 at dt = 2.5e-5 (relative to the response range).  Bound at dt = 1e-4 with margin,
# and the error must fall by at least 2x per 4x smaller step.
FMU_ME_ROUGH_REL_DT1E4 = 1e-3
FMU_ME_ROUGH_MIN_GAIN_4X = 2.0
# ecospy against fmpy on the same FMU, inputs held at the same communication points: the same
# binary makes the same calls, so the results are identical.
FMU_ECOSPY_ABS = 0.0
# Co-simulation of boom + sampled PD tip controller against the monolithic closed loop: the
# error falls like H^p; a zero-order hold gives p ~ 1.  Required observed order at least 0.8.
COSIM_MIN_ORDER = 0.8

# --- virtual rig and instruments (issue 2: joints.rig, joints.measure.instruments) -----------------
# Linear SDOF (2 kg, 11 Hz) against its closed forms (sine from rest, free decay): the exact
# modal path measured 1.8e-10 of the amplitude (the force's quadratic interpolation), RK4 at
# 0.2 ms 4.4e-9 (20 Hz drive, 5 s) and 5.2e-9 (10 s decay).  Bound ~20x the larger.
RIG_CLOSED_FORM_REL = 1e-7
# Coulomb free decay loses 4 fc / k per cycle exactly for pure Coulomb friction; the 1 mm/s
# microslip ramp (0.3 % of the peak velocity) lowers the loss by up to 2.5e-5 (measured).
RIG_COULOMB_DECAY_REL = 1e-3
# Steady-state air dashpot against k_eff, c_eff = k_air (wt)^2/(1+(wt)^2), c/(1+(wt)^2):
# measured <= 9e-9 (RK4 and exact, 5-50 Hz, after 20 s; transients e^-30 below).
RIG_DASHPOT_EQ_REL = 1e-6
# RK4 with event location on a rig with friction, bumpers (contact damping: a force jump),
# cubic wire, air dashpot and LVT friction, 1.5 s of 20 Hz ramped drive: measured 3.3e-8 of
# the amplitude at 0.1 ms, and 16x smaller per halving (fourth order); without event
# location it was 5e-4 and first order.  Bound 10x the error; at least 10x per halving.
RIG_RK4_ERR_AT_1E4 = 3e-7
RIG_RK4_MIN_GAIN_2X = 10.0
# Exact modal path against RK4 at the same 0.2 ms step (linear rig with dashpot; free mass
# under a 200 Hz random force): the difference is RK4's own error, measured 2e-9 and 3e-8.
RIG_EXACT_VS_RK4_REL = 3e-7
# After the automatic refinement the step * fastest rate met stays below STEP_RATE (0.05)
# times the slack (2) of joints.rig.
RIG_STEP_RATE_MAX = 0.1
# The motion between integration grid points (what a delayed channel sees) is the cubic
# Hermite interpolant of the state: error ~(w h)^4 / 384, 4e-9 at 5 Hz with a 0.5 ms step
# (measured 1.3e-9 against RK4 at 10 us).
RIG_BETWEEN_STEPS_REL = 1e-7
# The integrator's scalar force against the terms' vectorised force: the same formulas in
# another summation order, so rounding only.
RIG_SCALAR_FORCE_REL = 1e-12
# Rig record through paper instruments without noise, drift or gain error, against the
# truth delayed by each channel's pure delay + Bessel DC group delay, at 5 Hz: the 1 kHz
# Bessel's pass-band droop at 5 Hz is 8e-6 (measured 8.0-8.3e-6 on all four channels).
RIG_CHAIN_5HZ_REL = 3e-5
# The ramped sine's trajectory (5 Hz, 20 s, default ramp period) visits every cell of the
# paper's 20 x 20 grid whose centre is inside 0.9 of the state ellipse (measured 100 %; an
# integer number of cycles per ramp left 2 % of them empty).
RIG_COVERAGE_MIN = 0.99
# Measured noise standard deviation against the requested one, 1e5 samples: the standard
# error of a standard deviation is 1/sqrt(2n) = 0.22 %; bound ~9 standard errors.
INSTR_NOISE_REL = 0.02
# A pure delay is applied by evaluating the signal at t - delay: exact to rounding.
INSTR_DELAY_ABS = 1e-12
# Delay + 4-pole Bessel (FOH discretisation with the fourth-order hold correction) on a
# 50 Hz unit sine at 5 kHz against the analog response |H| sin(w (t - d) + arg H): measured
# 0.6e-9 .. 1.4e-8 of the amplitude (norms mag, phase, delay; automatic and 4 substeps).
INSTR_FILTER_ABS = 1e-7
# Bessel group delay flatness: 4-pole, -3 dB at 1 kHz, deviation from the DC value measured
# 5e-7 at 250 Hz and 1.2e-4 at 500 Hz (half the cutoff).
INSTR_GROUP_DELAY_FLAT_REL = 1e-3

# --- the paper study (cases/paper) --------------------------------------------------------
# Monte Carlo net-force error against the closed form of the force and accelerometer noise:
# one instrument set in the quick setting (4000 samples per ratio: the rms of white noise
# scatters by ~1 %), plus the residual calibration error the closed form leaves out (~0.1 %
# in-band below resonance); a factor 1.3 either way.
PAPER_ERROR_CLOSED_FORM_RATIO = 1.3

# --- synchronisation and calibration (joints.measure.calibration; issue 2, records) --------------
# Relative delays from a proof-mass record, 0.5 % noise on every channel: the target
# is "well below 10 us".  Measured on synthetic 5 kHz records (20 seeds x 3 channels):
# 0.78 us rms, 1.9 us at most over 60 s; 1.8 us rms, 3.6 us at most over 20 s (the tests'
# length); below 1 us on 30 s rig calibration runs (paper_instruments, 3 seeds).
CAL_DELAY_ABS = 5e-6
# Gains: measured 4e-5 rms, 1.0e-4 at most (60 s); 8e-5 rms, 1.9e-4 at most (20 s).
CAL_GAIN_REL = 3e-4
# |error| / reported std: jackknife z-scores measured 1.0-1.25 rms (delays), 1.1 (gains),
# 4.0 at most over 120 estimates; a bound of 5 fails on an uncertainty too small by 2x.
CAL_Z_MAX = 5.0
# Support of a proof mass on a 5 Hz suspension (damping ratio 0.02): k within 0.5 %, c within
# 2 % measured (2 seeds); the low band holds only a few bins of the resonance.
CAL_SUPPORT_K_REL = 0.02
CAL_SUPPORT_C_REL = 0.08
# Windowed-sinc fractional delay: response within 1.1e-5 of the ideal up to 0.4 fs.
CAL_SHIFT_REL = 3e-5
# Noise-free chain corrected with an estimated calibration, against the clean channels: the
# residual is the delay error times the signal's rms frequency (1 us at ~120 Hz rms: 7.5e-4).
CAL_APPLY_REL = 3e-3
# F - M0 a of the corrected free mass: force and acceleration share their delay error (their
# comparison is the most precise), measured 4e-5 of the force rms.
CAL_FNET_REL = 5e-4
# Two FMUs coupled by a spring the master computes (explicit exchange, forces held): the error
# grows like omega H per cycle; omega H = 7e-3 at H = 1e-4 s over ~3 cycles of the stiffer
# mode gives the observed 7.7e-3 of the response.
COSIM_SPRING_REL_H1E4 = 1e-2
# Model Exchange with the ideal Coulomb step regularised to a ramp of width v_reg, against the
# stepped law integrated by simulate at dt = 5e-6 s: the gap scales with v_reg (observed 4.8e-3
# at 1e-3 m/s, 4.9e-4 at 1e-4 m/s, 3.7e-5 at 1e-5 m/s of a 5 mm free decay).
FMU_ME_VREG_REL_1E4 = 1e-3
FMU_ME_VREG_MIN_GAIN_10X = 5.0
# The same ME run at CVode rtol 1e-8 and 1e-11 with friction and contact events: the event
# sequence does not change, only CVode's error (observed 6.7e-7).
FMU_ME_RTOL_INDEP_REL = 1e-5
# An FMU exported in the 'earth' state starts at the 1 g equilibrium and stays there: only the
# equilibrium solver's residual moves it (observed 5.6e-15 of the sag).
FMU_EARTH_STILL_REL = 1e-10
# cases/cosim (quick): Model Exchange (CVode rtol 1e-10) against RK4 at 1e-4 s across friction
# and bumper kinks, observed 2.9e-8; FMI 3.0 holding the sampled impulse for each 1e-4 s step,
# observed 3.0e-3; the closed loop at H = 1e-4 s against the monolithic loop, observed 3.4e-4.
CASE_COSIM_ME_REL = 1e-7
CASE_COSIM_FMI3_HELD_REL = 1e-2
CASE_COSIM_H1_REL = 1e-3

# --- Earth versus space on the paper study's joints (cases/paper, issue 3) ----------------
# Tangents of a surface are analytic: the identified cubic joint's Earth minus space tangent
# stiffness is 3 k3 (x0e^2 - x0s^2) (its microslip friction has no slope in x), the friction
# joint's slopes do not depend on x, the bumper joint in contact adds the contact k.  Sums of
# a few terms of ~1e4 N/m: rounding only.
PAPER_EARTH_SPACE_REL = 1e-9
# Ends of the friction band |k x - P| = F and the centre P / k: Brent roots polished to
# xtol ~1e-15 m on states of ~1e-3 m, rounding of k x - P beside P ~ 20 N: ~1e-12 relative.
PAPER_BAND_REL = 1e-9

# --- simulation-error refinement and scoring (structure.refine) -------------------------------
# A noise-free record simulated by the same RK4 from a law in the refined family: the
# refinement recovers the law to the optimiser's tolerance and the force interpolation's
# error (linear interpolation reproduces the record's own load exactly): 1e-5.
REFINE_EXACT_REL = 1e-5
# Rig at 3.5x its bandwidth (fs 250 Hz, force to 70 Hz, only t, force, x, 1 % noise, mass
# estimated): the refined c and k3 within the identify targets (3 %); measured over seeds
# 1-5: c 0.04-0.29 %, k3 0.18-0.95 %.  (k and the mass, correlated, came within 0.5 % on four
# seeds and 1.13 % on seed 3.)
REFINE_RIG_C_REL = 0.03
REFINE_RIG_K3_REL = 0.03
# "measurably nearer": the refined largest relative error below this fraction of the
# force-state fit's (measured ratios 0.07-0.44 over seeds 1-5; the force-state fit 0.75-8.1 %)
REFINE_RIG_NEARER = 0.8
# score of a linear law against its own record simulated on a finer grid: the force is
# interpolated band-limited (2e-6 of the amplitude) and RK4 at 0.15 rad per step, 1e-3 NRMSE
SCORE_SELF_NRMSE = 1e-3

# --- harmonic balance (structure.harmonic) --------------------------------------------------
# One harmonic of a Duffing oscillator against its closed form (the frequency-amplitude
# relation): the Newton tolerance is 1e-9 of the force scale and the AFT of a cubic is exact
# for Nt > 4 H, so only the solver's tolerance is left (measured ~4e-8).
HB_DUFFING_CLOSED_REL = 1e-6
# Several harmonics against steady-state RK4 (dt 1e-4 s, ~200 steps per period: error ~1e-7)
# run until the period repeats to 1e-8: the harmonics beyond H = 7 carry ~1e-6 (measured ~2e-5
# worst with the period-repeat criterion, away from the turning points).
HB_TIME_REL = 1e-4
# Friction (Coulomb ramp) and deadband booms: kinks in the law's slope converge as Nt^-2 in the
# AFT and as the decay of the harmonics in H; the target, of the curve's peak.
HB_NONSMOOTH_PEAK = 1e-3
# The RK4 step of those checks is converged to this of the peak (step halved, compared).
HB_STEP_CONVERGED = 1e-4
# One-harmonic EPMC backbone of a Coulomb link against the describing-function secant: the
# same first-harmonic balance, its Fourier integrals by the trapezoidal rule on 1024 samples
# against an adaptive quadrature; the ramp's corners leave ~1e-5 (measured 3e-6).
HB_BACKBONE_SECANT_REL = 1e-3
# The same sums formed another way (the links' linear terms by their coefficients, the slope
# blocks from FFT moments, banded or block LU instead of a full one): rounding, ~n eps for
# n ~ 1e3 terms, times the condition of the solves (~1e3 for these test matrices).
HB_ROUNDING_REL = 1e-11

# --- memory laws on the rig and their identification -------------------------------------------
# A Maxwell term on the rig (RK4 of its own state_rate, step * rate <= 0.05) against the air
# dashpot propagated exactly: RK4's global error, measured 7e-9 of the amplitude at 4 kHz.
MEMORY_RIG_AGREE = 1e-6
# The rig's Jenkins force against the play operator on its sampled path: the path between
# grid points is not monotone at a reversal (an overshoot ~ a h^2 / 8 of x) -- ~1e-4 of fs.
JENKINS_PATH_AGREE = 1e-3
# The targets: k and fs (Jenkins), k and c (Maxwell) within 3 % on rig records with
# 0.5 % noise and a calibrated chain; a record of another drive predicted within NRMSE 2 %.
MEMORY_PARAM_REL = 0.03
MEMORY_PREDICT_NRMSE = 0.02
# The shape parameters of the richer hysteresis laws on the same rig records (5 seeds):
# Bouc-Wen's beta gamma, beta delta and nu (how the loop bends) and the Iwan law's c_eq in
# microslip (0.3 phi_max) are set by the loops' rounded ends, a small part of each loop, the
# part nearest the noise of x (6.5 um on loops of ~3 mm): measured up to 4.6 % (Bouc-Wen)
# and 4.3 % (c_eq) off; 10 %.  The slopes and force levels (fs, kt, alpha, k_eq) are held
# to MEMORY_PARAM_REL.
MEMORY_SHAPE_REL = 0.10
# Iwan's chi and beta are weakly identified: the noise of x makes small reversals that the
# finest slip elements (widths down to 1e-3 phi_max ~ 0.7 um) follow, and the fit trades
# chi, beta and kt against it (the same records with a clean x: 0.04 %; with the noise and
# no smoothing: chi -48 %, beta -85 %).  With the states smoothed: chi up to 8.5 %, beta up
# to 16.2 % off over 5 seeds; 15 % and 25 %.
IWAN_CHI_REL = 0.15
IWAN_BETA_REL = 0.25
# Synthetic force along a known path with 0.5 % noise: the path fit recovers k and fs / c to
# ~noise / sqrt(n) ~ 1e-3; 1 % leaves a wide margin.
MEMORY_SYNTH_REL = 0.01
# The shape parameters of Iwan (chi, beta) and Bouc-Wen (gamma, delta, nu) on the same
# synthetic records: set by how the loops bend, seen through 0.5 % noise of x on the loops'
# rounded ends (measured 1-4 % off); 6 %.
MEMORY_SYNTH_SHAPE_REL = 0.06
# Refinement on a record simulated by the same core with the same steps (one segment, so every
# memory state starts from rest as in the record): the minimum is the truth; the optimiser's
# tolerances leave ~1e-6, 1e-3 leaves a margin.
MEMORY_REFINE_REL = 1e-3

# the delay refinement's x' and x'' applied in the low-passed signal's DCT domain against the
# time-domain Savitzky-Golay stencils on the float32 low-pass (rows a stencil's half-window in
# from the ends): the time-domain path carries the float32 rounding of the low-pass, amplified
# by the stencils (measured 2.4e-6 of the rms for d1, 4e-5 for d2; the DCT path is within
# 1.1e-6 and 1.9e-6 of a float64 reference); bounds about 3x
CHAN_BAND_D1_REL = 1e-5
CHAN_BAND_D2_REL = 1.5e-4
# the batched Welch PSD of channel_band against scipy.signal.welch with the same settings:
# the same sums in another order (measured 1e-12 of each bin at 10^6 samples)
CHAN_WELCH_REL = 1e-9
