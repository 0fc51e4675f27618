/* Compiled hydrodynamics passive callback for uwsim (constant current).
 *
 * The same equations, frames and order of terms as Simulator._apply_water in
 * ../simulator.py (Fossen 2011; see that file and ../hydro.py):
 *
 *   nu_r    = [v_b - v_c_b, omega_b],   v_c_b = R_nb^T v_c_n (constant NED current)
 *   tau_hyd = -C_A(nu_r) nu_r - D_l nu_r - D_q (|nu_r| o nu_r) + buoyancy at r_b
 *             + M_A nu_c',              nu_c' = [-omega_b x v_c_b, 0]
 *   tau     = tau_hyd + M_A[:, :3] (omega_b x v_b) + tau_cmd
 *   qfrc_passive += T^T S6 tau,         T = blockdiag(R_mj^T, I)
 *   d->M (free joint block) += T^T M_A_flu T, then mj_factorM.
 *
 * With a constant current the fluid acceleration a_c is zero, so the
 * Froude-Krylov force rho V a_c vanishes (M_A nu_c' does not), and the body's
 * position is not needed: xpos is not read.
 *
 * No MuJoCo header is used: Python passes raw pointers to the MjData arrays
 * (stable for the life of an MjData) and the addresses of mj_factorM and
 * mj_getState from the libmujoco that the `mujoco` package loaded. The mjModel
 * and mjData pointers are only compared, never dereferenced.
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
  double v_c_n[3];      /* constant current (m/s, NED) */
  double tau_cmd[6];    /* commanded wrench (FRD, about the origin) */
  /* divergence report, cleared by Python */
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

  const double* R = c->xmat; /* R_mj; R_nb[i][j] = S_i S_j R_mj[i][j] */
  double v_b[3], omega_b[3], v_c_b[3], nu_r[6];
  for (int i = 0; i < 3; i++) {
    v_b[i] = S3[i] * (R[i] * qvel[0] + R[3 + i] * qvel[1] + R[6 + i] * qvel[2]);
    omega_b[i] = S3[i] * qvel[3 + i];
    v_c_b[i] = 0.0; /* R_nb^T v_c_n */
    for (int k = 0; k < 3; k++) v_c_b[i] += S3[k] * S3[i] * R[3 * k + i] * c->v_c_n[k];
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

  /* + M_A nu_c',  nu_c' = [-omega_b x v_c_b, 0]  (Fossen 2011, eq. 10.8) */
  double wvc[3], nu_c_dot[6] = {0.0}, ma_nc[6];
  cross3(omega_b, v_c_b, wvc);
  for (int i = 0; i < 3; i++) nu_c_dot[i] = -wvc[i];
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
