/* The physics step of every simulated body, in one call per control tick (stick_mj/physics_step.py).

   Python pays ~1 us for each call into MuJoCo and ~7 us for the grips' rule written over Python
   floats: more than an mj_step of a climber (~8 us). Here the substeps, their actuator targets and
   motor noise, the grips' loads and the breaking rule run in C; the call returns after the step at
   which a grip broke, so that Python lets go of it (one implementation of that) before the next.

   Compiled with -ffp-contract=off: every load is the same IEEE expression as in Python's math. */

#include <math.h>
#include <string.h>

#include <mujoco/mujoco.h>

typedef struct {
  int k;                       /* effectors */
  int weld;                    /* 1: 6 rows a grip (3 force, 3 moment); 0: 3 rows (force) */
  const int* eq_effector;      /* effector of each equality (neq) */
  const int* tendon_effector;  /* effector of each tendon's friction row, -1: none (ntendon) */
  int limited;                 /* 0: the loads are only measured */
  double limit_force;          /* N */
  double dt;                   /* s, one physics step */
  double window;               /* s, how long the force may stay above the limit */
  double* state;               /* (6, k): overload time, breaks, peak force, peak moment, force, moment */
  int* broken;                 /* out: the effectors that broke at the last step measured */
  int nbroken;                 /* out: how many */
} grips;

/* The loads of the last step's constraint rows and the breaking rule; the number of breaks.
   MuJoCo orders the rows equality first (d->ne, one block per active grip), then friction
   (d->nf: the hands' moment tendons). */
int stick_measure(const mjModel* m, const mjData* d, grips* g) {
  (void)m;
  int k = g->k;
  double* over = g->state;
  double* breaks = g->state + k;
  double* peak_force = g->state + 2 * k;
  double* peak_moment = g->state + 3 * k;
  double* force = g->state + 4 * k;
  double* moment = g->state + 5 * k;
  for (int e = 0; e < k; e++) force[e] = moment[e] = 0.0;
  const mjtNum* f = d->efc_force;
  int ne = d->ne, rows = d->ne + d->nf, block = g->weld ? 6 : 3;
  for (int r = 0; r < ne; r += block) {
    int e = g->eq_effector[d->efc_id[r]];
    force[e] = sqrt(f[r] * f[r] + f[r + 1] * f[r + 1] + f[r + 2] * f[r + 2]);
    if (g->weld) moment[e] = sqrt(f[r + 3] * f[r + 3] + f[r + 4] * f[r + 4] + f[r + 5] * f[r + 5]);
  }
  for (int r = ne; r < rows; r++) {
    if (d->efc_type[r] == mjCNSTR_FRICTION_TENDON) {
      int e = g->tendon_effector[d->efc_id[r]];
      if (e >= 0) moment[e] = fabs(f[r]);
    }
  }
  int n = 0;
  for (int e = 0; e < k; e++) {
    if (force[e] > peak_force[e]) peak_force[e] = force[e];
    if (moment[e] > peak_moment[e]) peak_moment[e] = moment[e];
    if (g->limited) {
      over[e] = force[e] > g->limit_force ? over[e] + g->dt : 0.0;
      if (over[e] > g->window) {
        over[e] = 0.0;
        breaks[e] += 1.0;
        g->broken[n++] = e;
      }
    }
  }
  g->nbroken = n;
  return n;
}

/* Up to nstep physics steps (the first an mj_step2 when split: dm_control's legacy step), each
   after its row of ctrl (nstep x nu, or NULL: ctrl as it is) and of motor noise (nstep x nnoise
   generalised forces on noise_dof, or NULL); after each step the actuator forces and velocities
   are recorded (nstep x nu, or NULL) and the grips measured (g NULL: none). Returns the steps
   done: nstep, or fewer when a grip broke at the last of them (g->broken, g->nbroken). */
int stick_steps(const mjModel* m, mjData* d, grips* g, int nstep, int split, const mjtNum* ctrl,
                const mjtNum* noise, const int* noise_dof, int nnoise, mjtNum* actuator_force,
                mjtNum* actuator_velocity) {
  int nu = m->nu;
  if (g) g->nbroken = 0;
  for (int i = 0; i < nstep; i++) {
    if (ctrl) memcpy(d->ctrl, ctrl + i * nu, sizeof(mjtNum) * nu);
    if (noise) {
      for (int j = 0; j < nnoise; j++) d->qfrc_applied[noise_dof[j]] = noise[i * nnoise + j];
    }
    if (split && i == 0) {
      mj_step2(m, d);
    } else {
      mj_step(m, d);
    }
    if (actuator_force) {
      memcpy(actuator_force + i * nu, d->actuator_force, sizeof(mjtNum) * nu);
      memcpy(actuator_velocity + i * nu, d->actuator_velocity, sizeof(mjtNum) * nu);
    }
    if (g && stick_measure(m, d, g)) return i + 1;
  }
  return nstep;
}
