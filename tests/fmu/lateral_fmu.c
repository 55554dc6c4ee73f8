/* A test FMU (FMI 2.0, co-simulation and model exchange in one binary): a car's lateral motion
 * in lane-error coordinates, written here in C independently of bstune's own plants.
 *
 *   linear = 1: the states are e1 … e4 and the right-hand side is the linear lateral error
 *               model (Rajamani's, the paper's eq. (83)) from m, Iz, lf, lr, tw, Cf, Cr, vx.
 *   linear = 0: a single-track car with magic-formula tyres and exact slip angles; the states
 *               are e1, e3, vy, r and e2 = vy cos e3 + vx sin e3, e4 = r − ψ̇_des.
 *
 * Inputs: F_bs [N] (a yaw moment F_bs·tw/2), F_bs_kN [kN] (added to it, for the unit tests),
 * delta [rad], psi_dot_des [rad/s]. Co-simulation steps with RK4 (cs_substeps per step) on the
 * inputs held over the step. fail_time [s]: from that time on, the derivatives and steps fail.
 * Defines: BSTUNE_TEST_FMU_ONCE (one instance per process: a second fmi2Instantiate fails),
 * BSTUNE_TEST_FMU_NO_DOSTEP (fmi2DoStep not exported, for the importer's error). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi/fmi2_api.h"

#define EXPORT __attribute__((visibility("default")))

/* clang-format off */
enum {
  kF_bs = 0, kF_bs_kN, kDelta, kPsiDotDes,                                        /* inputs */
  kE1, kE2, kE3, kE4, kVxOut, kE1mm, kTimeOut,                                   /* outputs */
  kM, kIz, kLf, kLr, kTw, kCf, kCr, kVx, kMu, kLinear, kFailTime, kCsSubsteps,   /* parameters */
  kX0, kX1, kX2, kX3,                                                 /* continuous states */
  kDx0, kDx1, kDx2, kDx3,                                             /* their derivatives */
  kNumVariables
};
/* clang-format on */

static const double kDefaults[kNumVariables] = {
    [kM] = 1573,  [kIz] = 2873,   [kLf] = 1.1,        [kLr] = 1.58,
    [kTw] = 1.55, [kCf] = 160000, [kCr] = 160000,     [kVx] = 80.0 / 3.6,
    [kMu] = 1.0,  [kLinear] = 1,  [kFailTime] = 1e30, [kCsSubsteps] = 1};

typedef struct {
  double v[kNumVariables];
  double time;
  int initialised;
  fmi2CallbackFunctions callbacks;
  char name[64];
} Model;

#ifdef BSTUNE_TEST_FMU_ONCE
static int g_instances = 0;
#endif

static void Log(Model* m, fmi2Status status, const char* message) {
  if (m->callbacks.logger) {
    m->callbacks.logger(m->callbacks.componentEnvironment, m->name, status, "logStatusError", "%s",
                        message);
  }
}

/* The magic formula's lateral force with its slope at zero slip equal to the cornering
 * stiffness: D = mu·Fz, C = 1.9, B = C_alpha / (C·D). */
static double TyreForce(double c_alpha, double fz, double mu, double alpha) {
  const double c = 1.9, d = mu * fz, b = c_alpha / (c * d);
  return d * sin(c * atan(b * alpha));
}

/* dx/dt at x with the current inputs and parameters. */
static void Rhs(const Model* m, const double* x, double* dx) {
  const double* p = m->v;
  const double F = p[kF_bs] + 1000.0 * p[kF_bs_kN], delta = p[kDelta], pd = p[kPsiDotDes];
  const double mass = p[kM], Iz = p[kIz], lf = p[kLf], lr = p[kLr], tw = p[kTw];
  const double Cf = p[kCf], Cr = p[kCr], vx = p[kVx];
  if (p[kLinear] != 0.0) {
    const double a22 = -(Cf + Cr) / (mass * vx), a23 = (Cf + Cr) / mass;
    const double a24 = (Cr * lr - Cf * lf) / (mass * vx);
    const double a42 = (Cr * lr - Cf * lf) / (Iz * vx), a43 = (Cf * lf - Cr * lr) / Iz;
    const double a44 = -(Cf * lf * lf + Cr * lr * lr) / (Iz * vx);
    dx[0] = x[1];
    dx[1] = a22 * x[1] + a23 * x[2] + a24 * x[3] + Cf / mass * delta + (a24 - vx) * pd;
    dx[2] = x[3];
    dx[3] = a42 * x[1] + a43 * x[2] + a44 * x[3] + Cf * lf / Iz * delta + a44 * pd +
            tw / (2.0 * Iz) * F;
    return;
  }
  const double e3 = x[1], vy = x[2], r = x[3], g = 9.81;
  const double fzf = mass * g * lr / (lf + lr), fzr = mass * g * lf / (lf + lr);
  const double alpha_f = delta - atan2(vy + lf * r, vx), alpha_r = -atan2(vy - lr * r, vx);
  const double fyf = TyreForce(Cf, fzf, p[kMu], alpha_f), fyr = TyreForce(Cr, fzr, p[kMu], alpha_r);
  dx[0] = vy * cos(e3) + vx * sin(e3);
  dx[1] = r - pd;
  dx[2] = (fyf * cos(delta) + fyr) / mass - vx * r;
  dx[3] = (lf * fyf * cos(delta) - lr * fyr + 0.5 * tw * F) / Iz;
}

/* The outputs from the states and the inputs. */
static void Outputs(Model* m) {
  double* v = m->v;
  const double* x = v + kX0;
  if (v[kLinear] != 0.0) {
    v[kE1] = x[0], v[kE2] = x[1], v[kE3] = x[2], v[kE4] = x[3];
  } else {
    v[kE1] = x[0];
    v[kE2] = x[2] * cos(x[1]) + v[kVx] * sin(x[1]);
    v[kE3] = x[1];
    v[kE4] = x[3] - v[kPsiDotDes];
  }
  v[kVxOut] = v[kVx];
  v[kE1mm] = 1000.0 * v[kE1];
  v[kTimeOut] = m->time;
  Rhs(m, x, v + kDx0);
}

static int Failed(Model* m, const char* call) {
  if (m->time < m->v[kFailTime]) return 0;
  char message[160];
  snprintf(message, sizeof message, "%s: the test FMU fails from t = %g s on", call,
           m->v[kFailTime]);
  Log(m, fmi2Error, message);
  return 1;
}

EXPORT fmi2InstantiateTYPE fmi2Instantiate;
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean logging_on) {
  (void)type, (void)resources, (void)visible, (void)logging_on;
  if (!guid || strcmp(guid, "{bstune-test-lateral-fmu-1}") != 0) return NULL;
#ifdef BSTUNE_TEST_FMU_ONCE
  if (g_instances > 0) return NULL;
  ++g_instances;
#endif
  Model* m = (Model*)calloc(1, sizeof(Model));
  if (!m) return NULL;
  memcpy(m->v, kDefaults, sizeof kDefaults);
  if (functions) m->callbacks = *functions;
  snprintf(m->name, sizeof m->name, "%s", name ? name : "");
  return m;
}

EXPORT fmi2FreeInstanceTYPE fmi2FreeInstance;
void fmi2FreeInstance(fmi2Component c) {
#ifdef BSTUNE_TEST_FMU_ONCE
  if (c) --g_instances;
#endif
  free(c);
}

EXPORT fmi2SetupExperimentTYPE fmi2SetupExperiment;
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start_time, fmi2Boolean stop_time_defined,
                               fmi2Real stop_time) {
  (void)tolerance_defined, (void)tolerance, (void)stop_time_defined, (void)stop_time;
  ((Model*)c)->time = start_time;
  return fmi2OK;
}

EXPORT fmi2EnterInitializationModeTYPE fmi2EnterInitializationMode;
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Model* m = (Model*)c;
  if (!(m->v[kVx] > 0.0) || !(m->v[kM] > 0.0) || !(m->v[kIz] > 0.0)) {
    Log(m, fmi2Error, "vx, m and Iz must be > 0");
    return fmi2Error;
  }
  for (int i = 0; i < 4; ++i) m->v[kX0 + i] = 0.0;
  return fmi2OK;
}

EXPORT fmi2ExitInitializationModeTYPE fmi2ExitInitializationMode;
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  Model* m = (Model*)c;
  m->initialised = 1;
  Outputs(m);
  return fmi2OK;
}

EXPORT fmi2TerminateTYPE fmi2Terminate;
fmi2Status fmi2Terminate(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

EXPORT fmi2ResetTYPE fmi2Reset;
fmi2Status fmi2Reset(fmi2Component c) {
  Model* m = (Model*)c;
  memcpy(m->v, kDefaults, sizeof kDefaults);
  m->time = 0.0;
  m->initialised = 0;
  return fmi2OK;
}

EXPORT fmi2GetRealTYPE fmi2GetReal;
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  Model* m = (Model*)c;
  Outputs(m);
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] >= kNumVariables) return fmi2Error;
    value[i] = m->v[vr[i]];
  }
  return fmi2OK;
}

EXPORT fmi2SetRealTYPE fmi2SetReal;
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  Model* m = (Model*)c;
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] >= kNumVariables || (vr[i] >= kE1 && vr[i] <= kTimeOut)) {
      Log(m, fmi2Error, "fmi2SetReal: not an input or a parameter");
      return fmi2Error;
    }
    if (vr[i] >= kM && vr[i] < kX0 && m->initialised) {
      Log(m, fmi2Error, "fmi2SetReal: a parameter after initialisation");
      return fmi2Error;
    }
    m->v[vr[i]] = value[i];
  }
  return fmi2OK;
}

/* Model exchange. */
EXPORT fmi2EnterEventModeTYPE fmi2EnterEventMode;
fmi2Status fmi2EnterEventMode(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

EXPORT fmi2NewDiscreteStatesTYPE fmi2NewDiscreteStates;
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  (void)c;
  memset(info, 0, sizeof *info);
  return fmi2OK;
}

EXPORT fmi2EnterContinuousTimeModeTYPE fmi2EnterContinuousTimeMode;
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  (void)c;
  return fmi2OK;
}

EXPORT fmi2CompletedIntegratorStepTYPE fmi2CompletedIntegratorStep;
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_state_prior,
                                       fmi2Boolean* enter_event_mode,
                                       fmi2Boolean* terminate_simulation) {
  (void)c, (void)no_set_state_prior;
  *enter_event_mode = fmi2False;
  *terminate_simulation = fmi2False;
  return fmi2OK;
}

EXPORT fmi2SetTimeTYPE fmi2SetTime;
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  ((Model*)c)->time = time;
  return fmi2OK;
}

EXPORT fmi2SetContinuousStatesTYPE fmi2SetContinuousStates;
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  Model* m = (Model*)c;
  if (nx != 4) return fmi2Error;
  memcpy(m->v + kX0, x, 4 * sizeof(double));
  return fmi2OK;
}

EXPORT fmi2GetDerivativesTYPE fmi2GetDerivatives;
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
  Model* m = (Model*)c;
  if (nx != 4) return fmi2Error;
  if (Failed(m, "fmi2GetDerivatives")) return fmi2Error;
  Rhs(m, m->v + kX0, dx);
  return fmi2OK;
}

EXPORT fmi2GetContinuousStatesTYPE fmi2GetContinuousStates;
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  Model* m = (Model*)c;
  if (nx != 4) return fmi2Error;
  memcpy(x, m->v + kX0, 4 * sizeof(double));
  return fmi2OK;
}

#ifndef BSTUNE_TEST_FMU_NO_DOSTEP
/* Co-simulation: RK4 over the step with the inputs held. */
EXPORT fmi2DoStepTYPE fmi2DoStep;
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
  (void)no_set_prior;
  Model* m = (Model*)c;
  m->time = t;
  if (Failed(m, "fmi2DoStep")) return fmi2Error;
  const int n = m->v[kCsSubsteps] >= 1.0 ? (int)m->v[kCsSubsteps] : 1;
  const double dt = h / n;
  double* x = m->v + kX0;
  for (int s = 0; s < n; ++s) {
    double k1[4], k2[4], k3[4], k4[4], y[4];
    Rhs(m, x, k1);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + 0.5 * dt * k1[i];
    Rhs(m, y, k2);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + 0.5 * dt * k2[i];
    Rhs(m, y, k3);
    for (int i = 0; i < 4; ++i) y[i] = x[i] + dt * k3[i];
    Rhs(m, y, k4);
    for (int i = 0; i < 4; ++i) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
  }
  m->time = t + h;
  return fmi2OK;
}
#endif
