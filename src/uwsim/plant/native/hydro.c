/* The compiled hydrodynamics passive callback of uwsim: the glue around generated code.
 *
 * The physics is not written here. It comes from the force terms of ../../dynamics/terms.py
 * through ../water_kernel.py, compiled by CasADi's code generator into the
 * functions this file calls (uwsim.plant.native prepends that generated code to this
 * file before compiling):
 *
 *   uwsim_water_still(qvel, xmat, v_c_n, a_c_n, tau_cmd, theta) -> (qfrc, K)
 *       a steady uniform current (ConstantCurrent): a_c_n is not read;
 *   uwsim_water_accelerating(...) -> (qfrc, K)
 *       a current with acceleration (GaussMarkovCurrent);
 *   uwsim_gauss_markov_segment(t, P) -> (k, s)
 *       the segment k = floor(t / P) of time t and the position s in it, and
 *   uwsim_gauss_markov(x0, x1, s, P) -> (v_c_n, a_c_n)
 *       the Gauss-Markov current within one segment (both ../../dynamics/currents.py).
 *
 * qfrc is added to the free joint's qfrc_passive and K (the lower triangle of
 * T^T M_A T, row by row) to its 6x6 block of d->M, which is then re-factored.
 * The Python callback (../water.py) evaluates the very same functions.
 *
 *   uwsim_relative_velocity(qvel, xmat, v_c_n) -> nu_r
 *       the body velocity through the water (FRD), as ../water.py's relative_velocity.
 *
 * What stays here is plumbing: dispatch by model and data, the divergence
 * check, finding a segment's samples among those handed over, and uwsim_hydro_run, the loop of physics
 * steps run without Python between them (each step optionally first advancing the
 * actuators through actuators.c, which the build puts before this file). With a Gauss-Markov current the
 * callback reads t = d->time through mj_getState. MuJoCo sets d->time to each
 * stage's time before calling it (RK4: t, t + h/2, t + h/2, t + h;
 * mj_RungeKutta writes d->time = T[i-1] before each mj_forwardSkip; Euler and
 * the implicit integrators: t), so each stage sees what the Python callback
 * sees. The segment (k, s) of t, from the same generated function that
 * GaussMarkovCurrent._segment evaluates, joins x_k and x_{k+1}. Python (which owns the
 * random generator) hands over the samples x_{gm_k0} ... x_{gm_k0 + gm_n - 1}
 * before every mj_step, enough for every stage of that step (a step may
 * straddle one or several sample times); a stage whose segment is missing sets
 * failed = 2 and does nothing (it never extrapolates).
 *
 * No MuJoCo header is used: Python passes raw pointers to the MjData arrays
 * (stable for the life of an MjData) and the addresses of mj_factorM and
 * mj_getState from the libmujoco that the `mujoco` package loaded. The mjModel
 * and mjData pointers are only compared and handed back to MuJoCo, never
 * dereferenced.
 *
 * The layout of uwsim_hydro_ctx must match _Context in __init__.py.
 */

#include <math.h>
#include <stddef.h>

typedef void (*factorM_fn)(const void* m, void* d);
typedef void (*step_fn)(const void* m, void* d);
typedef void (*getState_fn)(const void* m, const void* d, double* state, int sig);
typedef int (*kernel_fn)(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);

typedef struct {
  /* dispatch: act only on this model and data */
  const void* model;
  void* data;
  /* views into the MjData (free joint's dofs, vehicle body) */
  const double* qvel;   /* 6: [v_world, omega_body] (NWU, FLU) */
  const double* xmat;   /* 9: R_mj, row-major */
  double* qfrc_passive; /* 6 */
  double* M;            /* d->M, sparse */
  int M_index[21];      /* d->M entries of the free joint's lower 6x6 triangle, row by row */
  /* MuJoCo functions */
  factorM_fn factorM;
  getState_fn getState;
  int state_time;       /* mjSTATE_TIME */
  double max_speed;
  const double* theta;  /* the packed water parameters (uwsim.dynamics.terms.pack_parameters) */
  double v_c_n[3];      /* constant current (m/s, NED); unused when gm_on */
  double tau_cmd[6];    /* commanded wrench (FRD, about the origin) */
  /* Gauss-Markov current (gm_on = 1), see the head of this file */
  int gm_on;
  double gm_period;     /* sample period P (s) */
  double gm_k0;         /* index k of the first sample handed over (an integer) */
  int gm_n;             /* number of samples handed over (0: none) */
  const double* gm_x;   /* gm_n x 3, row-major: [V, beta, alpha] at t = (gm_k0 + i) P */
  /* failure report, cleared by Python: 1 divergence, 2 Gauss-Markov segment missing */
  int failed;
  double fail_time;
  double fail_qvel[6];
  step_fn step;         /* mj_step */
} uwsim_hydro_ctx;

static uwsim_hydro_ctx* active;

/* Make ctx the context the callback serves; returns the previous one (may be NULL). */
uwsim_hydro_ctx* uwsim_hydro_activate(uwsim_hydro_ctx* ctx) {
  uwsim_hydro_ctx* previous = active;
  active = ctx;
  return previous;
}

/* Call a generated function with stack work arrays. */
static void call_kernel(kernel_fn f, const double** arg, double** res) {
  casadi_int iw[UWSIM_SZ_IW];
  double w[UWSIM_SZ_W];
  f(arg, res, iw, w, 0);
}

/* v_c_n(t) and a_c_n(t) of the Gauss-Markov current from the samples handed over.
 * Returns 0 when t's segment was not handed over. */
static int gauss_markov(const uwsim_hydro_ctx* c, double t, double v_c_n[3], double a_c_n[3]) {
  const double P = c->gm_period;
  double k, s;
  const double* where[UWSIM_SZ_ARG] = {&t, &P};
  double* segment[UWSIM_SZ_RES] = {&k, &s};
  call_kernel(uwsim_gauss_markov_segment, where, segment);
  const double i = k - c->gm_k0;
  if (!(i >= 0.0 && i + 1.0 < (double)c->gm_n)) return 0; /* also catches NaN */
  const double* x0 = c->gm_x + 3 * (long)i;
  const double* arg[UWSIM_SZ_ARG] = {x0, x0 + 3, &s, &P};
  double* res[UWSIM_SZ_RES] = {v_c_n, a_c_n};
  call_kernel(uwsim_gauss_markov, arg, res);
  return 1;
}

/* The MuJoCo passive callback (mjfGeneric). */
void uwsim_hydro_passive(const void* m, void* d) {
  uwsim_hydro_ctx* c = active;
  if (c == NULL || m != c->model || d != c->data || c->failed) return;

  const double* qvel = c->qvel;
  for (int i = 0; i < 6; i++) {
    if (!(fabs(qvel[i]) < c->max_speed)) { /* also catches NaN */
      c->failed = 1;
      for (int k = 0; k < 6; k++) c->fail_qvel[k] = qvel[k];
      c->getState(m, d, &c->fail_time, c->state_time);
      return;
    }
  }

  /* the current now: constant, or Gauss-Markov at this stage's time */
  const double* v_c_n = c->v_c_n;
  double gm_v[3], a_c_n[3] = {0.0, 0.0, 0.0};
  if (c->gm_on) {
    double t;
    c->getState(m, d, &t, c->state_time);
    if (!gauss_markov(c, t, gm_v, a_c_n)) {
      c->failed = 2;
      c->fail_time = t;
      for (int k = 0; k < 6; k++) c->fail_qvel[k] = qvel[k];
      return;
    }
    v_c_n = gm_v;
  }

  double qfrc[6], K[21];
  const double* arg[UWSIM_SZ_ARG] = {qvel, c->xmat, v_c_n, a_c_n, c->tau_cmd, c->theta};
  double* res[UWSIM_SZ_RES] = {qfrc, K};
  call_kernel(c->gm_on ? uwsim_water_accelerating : uwsim_water_still, arg, res);
  for (int i = 0; i < 6; i++) c->qfrc_passive[i] += qfrc[i];
  for (int n = 0; n < 21; n++) c->M[c->M_index[n]] += K[n];
  c->factorM(m, d);
}

/* True when the Gauss-Markov samples handed over serve every stage of a step of h from t:
 * gm_k0 <= t / P and (t + h) / P < gm_k0 + gm_n - 2, the test of NativeHydro.window in Python. */
static int window_covers(const uwsim_hydro_ctx* c, double t, double h) {
  const double P = c->gm_period;
  return c->gm_k0 <= t / P && (t + h) / P < c->gm_k0 + (double)(c->gm_n - 2);
}

/* The body velocity through the water nu_r (FRD) now, at time t; 0 when the Gauss-Markov
 * segment of t is missing (then failed = 2, as in the callback). */
static int relative_velocity(uwsim_hydro_ctx* c, double t, double nu_r[6]) {
  const double* v_c_n = c->v_c_n;
  double gm_v[3], gm_a[3];
  if (c->gm_on) {
    if (!gauss_markov(c, t, gm_v, gm_a)) {
      c->failed = 2;
      c->fail_time = t;
      for (int k = 0; k < 6; k++) c->fail_qvel[k] = c->qvel[k];
      return 0;
    }
    v_c_n = gm_v;
  }
  const double* arg[UWSIM_SZ_ARG] = {c->qvel, c->xmat, v_c_n};
  double* res[UWSIM_SZ_RES] = {nu_r};
  call_kernel(uwsim_relative_velocity, arg, res);
  return 1;
}

/* Up to n physics steps of h (s) with this context's water; returns the number taken.
 *
 * With actuators (act not NULL) each step first advances them over [t, t + h] at the
 * velocity through the water at t and holds tau_user + their wrench over the step
 * (zero-order hold), as Simulator._step_with_actuators does in Python. Stops after a
 * step that failed, and before a step whose Gauss-Markov samples were not handed over
 * (Python hands them over and calls again). The context must be active and the
 * callback installed. */
int uwsim_hydro_run(uwsim_hydro_ctx* c, const uwsim_actuators* act, const double* tau_user,
                    int n, double h) {
  for (int k = 0; k < n; k++) {
    double t;
    c->getState(c->model, c->data, &t, c->state_time);
    if (c->gm_on && !window_covers(c, t, h)) return k;
    if (act != NULL) {
      double nu_r[6];
      if (!relative_velocity(c, t, nu_r)) return k;
      uwsim_actuators_step(act, t, nu_r);
      for (int i = 0; i < 6; i++) c->tau_cmd[i] = tau_user[i] + act->wrench[i];
    }
    c->step(c->model, c->data);
    if (c->failed) return k + 1;
  }
  return n;
}
