/* uwsim's thrusters and fins, one physics step at a time, in C.
 *
 * The same equations, in the same order, as ActuatorSet.step and ActuatorSet.wrench
 * (../actuators.py), which compose the pure functions of ../../dynamics/actuator_models.py;
 * that Python code is the reference and tests/test_native_actuators.py holds the two
 * together to 1e-9. For a step of dt from time t each actuator
 *
 *   1. saturates its command and applies its dead band (a thruster command of smaller
 *      magnitude than the band asks for zero);
 *   2. moves toward it with the first-order lag's exact zero-order-hold update
 *      x + (1 - exp(-dt / tau)) (target - x) (the gain is computed once in Python,
 *      ActuatorSet.prepare_step, so both paths use the same number);
 *   3. is rate limited (|change| <= rate_limit dt) and kept within its range;
 *   4. is stuck at its fault value from the fault's time on (t + 1e-12 >= time).
 *
 * The wrench (FRD, about the body origin) is then computed from the new states and the
 * body velocity relative to the water nu_r at t: thrusters tau = B_t T(x), with the rotor
 * law T = clip(k omega |omega|, T_min, T_max) (Fossen 2011, Ch. 12); fins the quadratic
 * lift and drag of actuator_models.fin_plane_forces in the plane normal to each hinge.
 *
 * All arrays belong to the ActuatorSet (numpy buffers, stable for its life); the layout of
 * uwsim_actuators must match _Actuators in actuation.py.
 */

typedef struct {
  int n_thrusters;
  int n_fins;
  const double* command;     /* n_thrusters + n_fins: N or rad/s (thrusters), rad (fins) */
  const double* fault_time;  /* n_thrusters + n_fins: stuck from this time on (s); inf: never */
  const double* fault_value; /* n_thrusters + n_fins: the stuck state (command units) */
  /* thrusters */
  double* x;                 /* state: thrust (N) or rotor speed (rad/s) */
  const double* t_gain;      /* 1 - exp(-dt / tau) */
  const double* t_step;      /* rate_limit dt (inf: none) */
  const double* t_lo;        /* command range (N or rad/s) */
  const double* t_hi;
  const double* t_dead_band; /* command units */
  const int* t_rotor;        /* 1: rotor (state = rotor speed), 0: thrust */
  const double* t_k;         /* rotor constant k (N s^2/rad^2) */
  const double* t_min;       /* thrust range (N) */
  const double* t_max;
  const double* B_t;         /* 6 x n_thrusters, row-major: wrench of 1 N of each thruster */
  /* fins */
  double* delta;             /* state: fin angle (rad) */
  double* alpha;             /* out: angle of attack in the last step (rad) */
  const double* f_gain;
  const double* f_step;
  const double* f_limit;     /* angle limit (rad, symmetric) */
  const double* f_lift;      /* 0.5 rho A C_L (N s^2/m^2 per rad) */
  const double* f_drag;      /* 0.5 rho A C_D (per rad^2) */
  const double* f_stall;     /* stall angle (rad) */
  const double* f_Bx;        /* 6 x n_fins, row-major: wrench of a unit force along the chord */
  const double* f_Bn;        /* 6 x n_fins, row-major: ... along n = hinge x chord */
  double* wrench;            /* out: 6, FRD, about the origin */
} uwsim_actuators;

/* np.minimum(np.maximum(v, lo), hi), NaN kept. */
static double clip(double v, double lo, double hi) {
  v = v < lo ? lo : v;
  return v > hi ? hi : v;
}

/* One thruster over the step: saturation, dead band, lag, rate limit (steps 1-3). */
static void thruster_step(const uwsim_actuators* a, int j) {
  double target = clip(a->command[j], a->t_lo[j], a->t_hi[j]);
  if (fabs(target) < a->t_dead_band[j]) target = 0.0;
  const double dx = clip(a->t_gain[j] * (target - a->x[j]), -a->t_step[j], a->t_step[j]);
  a->x[j] = clip(a->x[j] + dx, a->t_lo[j], a->t_hi[j]);
}

/* One fin's servo over the step: angle limit, lag, rate limit (steps 1-3). */
static void fin_step(const uwsim_actuators* a, int j) {
  const double lim = a->f_limit[j];
  const double target = clip(a->command[a->n_thrusters + j], -lim, lim);
  const double dd = clip(a->f_gain[j] * (target - a->delta[j]), -a->f_step[j], a->f_step[j]);
  a->delta[j] = clip(a->delta[j] + dd, -lim, lim);
}

/* Thrust (N) of thruster j at its state: the state itself, or the rotor law. */
static double thrust_of(const uwsim_actuators* a, int j) {
  const double x = a->x[j];
  if (!a->t_rotor[j]) return x;
  return clip(a->t_k[j] * x * fabs(x), a->t_min[j], a->t_max[j]);
}

/* np.mod(v, pi) for finite v: the remainder with the sign of pi, as numpy computes it. */
static double mod_pi(double v) {
  double r = fmod(v, M_PI);
  if (r != 0.0) {
    if (r < 0.0) r += M_PI;
  } else {
    r = 0.0;
  }
  return r;
}

/* Lift plus drag of fin j in its flow plane (actuator_models.fin_plane_forces):
 * alpha = delta - atan2(v_n, v_x) folded into [-pi/2, pi/2), L = k_L clip(alpha, +-stall) V^2,
 * D = k_D alpha^2 V^2, F_x = -(L v_n + D v_x) / V, F_n = (L v_x - D v_n) / V (L, D per V^2). */
static void fin_plane_force(const uwsim_actuators* a, int j, double v_x, double v_n,
                            double* F_x, double* F_n) {
  const double V2 = v_x * v_x + v_n * v_n;
  double alpha = a->delta[j] - atan2(v_n, v_x);
  alpha = mod_pi(alpha + 0.5 * M_PI) - 0.5 * M_PI;
  const double lift = a->f_lift[j] * clip(alpha, -a->f_stall[j], a->f_stall[j]);
  const double drag = a->f_drag[j] * alpha * alpha;
  const double V = sqrt(V2);
  *F_x = -(lift * v_n + drag * v_x) * V;
  *F_n = (lift * v_x - drag * v_n) * V;
  a->alpha[j] = alpha;
}

/* The wrench of the present states at nu_r (FRD): B_t T + B_x F_x + B_n F_n, where the fin's
 * in-plane velocity is v_x = B_x^T nu_r, v_n = B_n^T nu_r (the columns [e; r x e] map a force
 * at r to its wrench and nu_r to the velocity of r along e). */
static void actuator_wrench(const uwsim_actuators* a, const double nu_r[6]) {
  const int nt = a->n_thrusters, nf = a->n_fins;
  double tau[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  for (int j = 0; j < nt; j++) {
    const double T = thrust_of(a, j);
    for (int i = 0; i < 6; i++) tau[i] += a->B_t[i * nt + j] * T;
  }
  for (int j = 0; j < nf; j++) {
    double v_x = 0.0, v_n = 0.0, F_x, F_n;
    for (int i = 0; i < 6; i++) {
      v_x += nu_r[i] * a->f_Bx[i * nf + j];
      v_n += nu_r[i] * a->f_Bn[i * nf + j];
    }
    fin_plane_force(a, j, v_x, v_n, &F_x, &F_n);
    for (int i = 0; i < 6; i++) tau[i] += a->f_Bx[i * nf + j] * F_x + a->f_Bn[i * nf + j] * F_n;
  }
  for (int i = 0; i < 6; i++) a->wrench[i] = tau[i];
}

/* Advance every actuator over the step from t (s) and compute their wrench at nu_r (FRD). */
void uwsim_actuators_step(const uwsim_actuators* a, double t, const double nu_r[6]) {
  const int nt = a->n_thrusters, nf = a->n_fins;
  for (int j = 0; j < nt; j++) thruster_step(a, j);
  for (int j = 0; j < nf; j++) fin_step(a, j);
  for (int i = 0; i < nt + nf; i++) {
    if (t + 1e-12 >= a->fault_time[i]) { /* step 4: failed, stuck */
      if (i < nt) a->x[i] = a->fault_value[i];
      else a->delta[i - nt] = a->fault_value[i];
    }
  }
  actuator_wrench(a, nu_r);
}
