/* Compiled hydrodynamics passive callback for uwsim.
 *
 * Serves two currents: a constant one (ConstantCurrent) and a Gauss-Markov one
 * (GaussMarkovCurrent: uniform in space, its speed V, direction beta and
 * vertical angle alpha sampled every P seconds and joined linearly in time).
 * Any other current (FieldCurrent, user models) runs the Python callback.
 *
 * The same equations, frames and order of terms as Simulator._apply_water in
 * ../simulator.py (Fossen 2011; see that file and ../hydro.py):
 *
 *   nu_r    = [v_b - v_c_b, omega_b],   v_c_b = R_nb^T v_c_n(t),  a_c_b = R_nb^T a_c_n(t)
 *   tau_hyd = -C_A(nu_r) nu_r - D_l nu_r - D_q (|nu_r| o nu_r) + buoyancy at r_b
 *             + [rho V a_c_b, r_b x rho V a_c_b]     (Froude-Krylov, at the CB)
 *             + M_A nu_c',              nu_c' = [a_c_b - omega_b x v_c_b, 0]
 *   tau     = tau_hyd + M_A[:, :3] (omega_b x v_b) + tau_cmd
 *   qfrc_passive += T^T S6 tau,         T = blockdiag(R_mj^T, I)
 *   d->M (free joint block) += T^T M_A_flu T, then mj_factorM.
 *
 * Constant current (gm_on == 0): v_c_n is fixed and a_c = 0, so the
 * Froude-Krylov term vanishes (M_A nu_c' does not); neither time nor the
 * body's position is read, and the a_c terms are not even added.
 *
 * Gauss-Markov current (gm_on == 1): the callback reads t = d->time through
 * mj_getState. MuJoCo sets d->time to each stage's time before calling it
 * (RK4: t, t + h/2, t + h/2, t + h; mj_RungeKutta writes d->time = T[i-1]
 * before each mj_forwardSkip; Euler and the implicit integrators: t), so each
 * stage sees what the Python callback sees. With k = floor(t / P) and
 * s = (t - k P) / P, x = (1 - s) x_k + s x_{k+1}, x' = (x_{k+1} - x_k) / P,
 * v_c_n = V [ca cb, ca sb, sa] and a_c_n its time derivative, exactly as
 * GaussMarkovCurrent.velocity / acceleration in ../currents.py. Python (which
 * owns the random generator) hands over the samples x_{gm_k0} ...
 * x_{gm_k0 + gm_n - 1} before every mj_step, enough for every stage of that
 * step (a step may straddle one or several sample times); a stage whose
 * segment is missing sets failed = 2 and does nothing (it never extrapolates).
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
typedef void (*getState_fn)(const void* m, const void* d, double* state, int sig);

typedef struct {
  /* dispatch: act only on this model and data */
  const void* model;
  void* data;
  /* views into the MjData (free joint's dofs, vehicle body) */
  const double* qvel;   /* 6: [v_world, omega_body] (NWU, FLU) */
  const double* xmat;   /* 9: R_mj, row-major */
  double* qfrc_passive; /* 6 */
  double* M;            /* d->M, sparse */
  int M_index[21];      /* d->M entries of the free joint's lower 6x6 triangle */
  int K_index[21];      /* the same entries as 6 i + j of a dense 6x6 */
  /* MuJoCo functions */
  factorM_fn factorM;
  getState_fn getState;
  int state_time;       /* mjSTATE_TIME */
  /* parameters (FRD about the body origin, except M_A_flu) */
  double max_speed;
  double B;             /* buoyancy (N) */
  double r_b[3];        /* centre of buoyancy (m) */
  double M_A[36];       /* added mass, row-major */
  double M_A_flu[36];   /* S6 M_A S6 */
  double D_l[36];
  double D_q[36];
  double v_c_n[3];      /* constant current (m/s, NED); unused when gm_on */
  double tau_cmd[6];    /* commanded wrench (FRD, about the origin) */
  /* Gauss-Markov current (gm_on = 1), see the head of this file */
  int gm_on;
  double rho_V;         /* rho * displaced volume (kg) */
  double gm_period;     /* sample period P (s) */
  double gm_k0;         /* index k of the first sample handed over (an integer) */
  int gm_n;             /* number of samples handed over (0: none) */
  const double* gm_x;   /* gm_n x 3, row-major: [V, beta, alpha] at t = (gm_k0 + i) P */
  /* failure report, cleared by Python: 1 divergence, 2 Gauss-Markov segment missing */
  int failed;
  double fail_time;
  double fail_qvel[6];
} uwsim_hydro_ctx;

static uwsim_hydro_ctx* active;

/* Make ctx the context the callback serves; returns the previous one (may be NULL). */
uwsim_hydro_ctx* uwsim_hydro_activate(uwsim_hydro_ctx* ctx) {
  uwsim_hydro_ctx* previous = active;
  active = ctx;
  return previous;
}

static void cross3(const double a[3], const double b[3], double out[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

/* out = A x for a row-major n x n matrix A */
static void matvec(int n, const double* A, const double* x, double* out) {
  for (int i = 0; i < n; i++) {
    double s = 0.0;
    for (int j = 0; j < n; j++) s += A[n * i + j] * x[j];
    out[i] = s;
  }
}

static const double S3[3] = {1.0, -1.0, -1.0};

/* v_c_n(t) and a_c_n(t) of the Gauss-Markov current, in the order of operations of
 * GaussMarkovCurrent.velocity / acceleration. Returns 0 when t's segment was not
 * handed over. */
static int gauss_markov(const uwsim_hydro_ctx* c, double t, double v_c_n[3], double a_c_n[3]) {
  const double P = c->gm_period;
  const double k = floor(t / P);
  const double i = k - c->gm_k0;
  if (!(i >= 0.0 && i + 1.0 < (double)c->gm_n)) return 0; /* also catches NaN */
  const double* x0 = c->gm_x + 3 * (long)i;
  const double* x1 = x0 + 3;
  const double s = (t - k * P) / P;
  const double V = (1.0 - s) * x0[0] + s * x1[0];
  const double beta = (1.0 - s) * x0[1] + s * x1[1];
  const double alpha = (1.0 - s) * x0[2] + s * x1[2];
  const double dV = (x1[0] - x0[0]) / P;
  const double db = (x1[1] - x0[1]) / P;
  const double da = (x1[2] - x0[2]) / P;
  const double ca = cos(alpha), sa = sin(alpha), cb = cos(beta), sb = sin(beta);
  v_c_n[0] = V * ca * cb;
  v_c_n[1] = V * ca * sb;
  v_c_n[2] = V * sa;
  a_c_n[0] = dV * ca * cb - V * sa * da * cb - V * ca * sb * db;
  a_c_n[1] = dV * ca * sb - V * sa * da * sb + V * ca * cb * db;
  a_c_n[2] = dV * sa + V * ca * da;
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
  double gm_v[3], a_c_n[3];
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

  const double* R = c->xmat; /* R_mj; R_nb[i][j] = S_i S_j R_mj[i][j] */
  double v_b[3], omega_b[3], v_c_b[3], nu_r[6];
  for (int i = 0; i < 3; i++) {
    v_b[i] = S3[i] * (R[i] * qvel[0] + R[3 + i] * qvel[1] + R[6 + i] * qvel[2]);
    omega_b[i] = S3[i] * qvel[3 + i];
    v_c_b[i] = 0.0; /* R_nb^T v_c_n */
    for (int k = 0; k < 3; k++) v_c_b[i] += S3[k] * S3[i] * R[3 * k + i] * v_c_n[k];
    nu_r[i] = v_b[i] - v_c_b[i];
    nu_r[3 + i] = omega_b[i];
  }

  /* -C_A(nu_r) nu_r = -[w x p1, v x p1 + w x p2],  p = M_A nu_r (Fossen 2011, eq. 6.43) */
  double p[6], wp1[3], vp1[3], wp2[3];
  matvec(6, c->M_A, nu_r, p);
  cross3(nu_r + 3, p, wp1);
  cross3(nu_r, p, vp1);
  cross3(nu_r + 3, p + 3, wp2);
  double tau[6];
  for (int i = 0; i < 3; i++) {
    tau[i] = -wp1[i];
    tau[3 + i] = -(vp1[i] + wp2[i]);
  }

  /* -D_l nu_r - D_q (|nu_r| o nu_r)  (Fossen 2011, eqs. 6.59-6.61) */
  double aa[6], dl[6], dq[6];
  for (int i = 0; i < 6; i++) aa[i] = fabs(nu_r[i]) * nu_r[i];
  matvec(6, c->D_l, nu_r, dl);
  matvec(6, c->D_q, aa, dq);
  for (int i = 0; i < 6; i++) tau[i] += -dl[i] - dq[i];

  /* buoyancy B at r_b: f = R_nb^T [0, 0, -B]  (Fossen 2011, eq. 4.6) */
  double f_b[3], m_b[3];
  for (int i = 0; i < 3; i++) f_b[i] = -c->B * (S3[i] * S3[2] * R[6 + i]);
  cross3(c->r_b, f_b, m_b);
  for (int i = 0; i < 3; i++) {
    tau[i] += f_b[i];
    tau[3 + i] += m_b[i];
  }

  /* + M_A nu_c',  nu_c' = [a_c_b - omega_b x v_c_b, 0]  (Fossen 2011, eq. 10.8, a_c added)
   * + Froude-Krylov rho V a_c_b at the CB (seed 000, eqs. 5-7); a_c = 0 for a constant current */
  double wvc[3], nu_c_dot[6] = {0.0}, ma_nc[6];
  cross3(omega_b, v_c_b, wvc);
  if (c->gm_on) {
    double a_c_b[3], f_fk[3], m_fk[3];
    for (int i = 0; i < 3; i++) {
      a_c_b[i] = 0.0; /* R_nb^T a_c_n */
      for (int k = 0; k < 3; k++) a_c_b[i] += S3[k] * S3[i] * R[3 * k + i] * a_c_n[k];
      nu_c_dot[i] = a_c_b[i] - wvc[i];
      f_fk[i] = c->rho_V * a_c_b[i];
    }
    cross3(c->r_b, f_fk, m_fk);
    for (int i = 0; i < 3; i++) {
      tau[i] += f_fk[i];
      tau[3 + i] += m_fk[i];
    }
  } else {
    for (int i = 0; i < 3; i++) nu_c_dot[i] = -wvc[i];
  }
  matvec(6, c->M_A, nu_c_dot, ma_nc);
  for (int i = 0; i < 6; i++) tau[i] += ma_nc[i];

  /* + M_A[:, :3] (omega_b x v_b): M_A nu' written in qvel coordinates */
  double wv[3];
  cross3(omega_b, v_b, wv);
  for (int i = 0; i < 6; i++) {
    tau[i] += c->M_A[6 * i] * wv[0] + c->M_A[6 * i + 1] * wv[1] + c->M_A[6 * i + 2] * wv[2];
  }

  /* + commanded wrench; qfrc_passive += T^T S6 tau */
  for (int i = 0; i < 6; i++) tau[i] += c->tau_cmd[i];
  for (int i = 0; i < 3; i++) {
    double s = 0.0;
    for (int k = 0; k < 3; k++) s += R[3 * i + k] * (S3[k] * tau[k]);
    c->qfrc_passive[i] += s;
    c->qfrc_passive[3 + i] += S3[i] * tau[3 + i];
  }

  /* K = T^T M_A_flu T = [[R A11 R^T, R A12], [A21 R^T, A22]] into d->M, then re-factor */
  const double* A = c->M_A_flu;
  double K[36], RA[9];
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      double s = 0.0, s12 = 0.0;
      for (int k = 0; k < 3; k++) {
        s += R[3 * i + k] * A[6 * k + j];
        s12 += R[3 * i + k] * A[6 * k + 3 + j];
      }
      RA[3 * i + j] = s;
      K[6 * i + 3 + j] = s12;
      K[6 * (3 + i) + 3 + j] = A[6 * (3 + i) + 3 + j];
    }
  }
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) {
      double s = 0.0, s21 = 0.0;
      for (int k = 0; k < 3; k++) {
        s += RA[3 * i + k] * R[3 * j + k];
        s21 += A[6 * (3 + i) + k] * R[3 * j + k];
      }
      K[6 * i + j] = s;
      K[6 * (3 + i) + j] = s21;
    }
  }
  for (int n = 0; n < 21; n++) c->M[c->M_index[n]] += K[c->K_index[n]];
  c->factorM(m, d);
}
