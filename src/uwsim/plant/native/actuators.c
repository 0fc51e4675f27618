/* uwsim's thrusters and fins, one physics step at a time: the loop around generated code.
 *
 * The physics is not written here. Each actuator's step (saturation and dead band, the
 * lag's exact zero-order-hold step, rate limit, range, fault) and its wrench come from
 * ../../dynamics/actuator_models.py through ../actuator_kernel.py, compiled by CasADi's code
 * generator into the functions this file calls (uwsim.plant.native puts that generated code
 * before this file):
 *
 *   uwsim_thruster_step(command, x, t, theta, tau) -> (x_next, tau_next)
 *   uwsim_fin_step(command, delta, t, nu_r, theta, tau) -> (delta_next, alpha, tau_next)
 *
 * tau_next is tau, the wrench of the actuators before this one, plus this one's (the sum is
 * passed along, never added here: two 6-vectors used in turn as input and output).
 *
 * theta is the actuator's row of the set's packed coefficients (actuator_kernel's
 * THRUSTER_PARAMETERS and FIN_PARAMETERS, with the per-step lag gains and largest changes
 * that ActuatorSet.prepare_step writes). The Python path (ActuatorSet.step) evaluates the
 * very same functions, one call per actuator inlined into one Function of the set.
 *
 * All arrays belong to the ActuatorSet (numpy buffers, stable for its life); the layout of
 * uwsim_actuators must match _Actuators in __init__.py.
 */

typedef struct {
  int n_thrusters;
  int n_fins;
  const double* command; /* n_thrusters + n_fins: N or rad/s (thrusters), rad (fins) */
  const double* t_theta; /* n_thrusters x UWSIM_THRUSTER_NP, row-major */
  const double* f_theta; /* n_fins x UWSIM_FIN_NP, row-major */
  double* x;             /* state: thrust (N) or rotor speed (rad/s) */
  double* delta;         /* state: fin angle (rad) */
  double* alpha;         /* out: angle of attack in the last step (rad) */
  double* wrench;        /* out: 6, FRD, about the origin */
} uwsim_actuators;

/* Advance every actuator over the step from t (s) and sum their wrenches at nu_r (FRD). */
__attribute__((flatten)) void uwsim_actuators_step(const uwsim_actuators* a, double t, const double nu_r[6]) {
  casadi_int iw[UWSIM_SZ_IW];
  double w[UWSIM_SZ_W], tau[2][6] = {{0.0, 0.0, 0.0, 0.0, 0.0, 0.0}}, next, alpha;
  const double* arg[UWSIM_SZ_ARG];
  double* res[UWSIM_SZ_RES];
  const int nt = a->n_thrusters;
  int k = 0; /* tau[k]: the sum so far */
  for (int j = 0; j < nt; j++, k = 1 - k) {
    arg[0] = a->command + j; arg[1] = a->x + j; arg[2] = &t; arg[3] = a->t_theta + UWSIM_THRUSTER_NP * j;
    arg[4] = tau[k];
    res[0] = &next; res[1] = tau[1 - k];
    uwsim_thruster_step(arg, res, iw, w, 0);
    a->x[j] = next;
  }
  for (int j = 0; j < a->n_fins; j++, k = 1 - k) {
    arg[0] = a->command + nt + j; arg[1] = a->delta + j; arg[2] = &t; arg[3] = nu_r;
    arg[4] = a->f_theta + UWSIM_FIN_NP * j; arg[5] = tau[k];
    res[0] = &next; res[1] = &alpha; res[2] = tau[1 - k];
    uwsim_fin_step(arg, res, iw, w, 0);
    a->delta[j] = next;
    a->alpha[j] = alpha;
  }
  for (int i = 0; i < 6; i++) a->wrench[i] = tau[k][i];
}
