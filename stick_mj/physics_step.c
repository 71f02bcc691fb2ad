/* The physics step of every simulated body, in one call per control tick (stick_mj/physics_step.py).

   Python pays ~1 us for each call into MuJoCo and ~7 us for the grips' rule written over Python
   floats: more than an mj_step of a climber (~8 us). Here the substeps, their actuator targets and
   motor noise, the grips' loads and the breaking rule run in C; the call returns after the step at
   which a grip broke, so that Python lets go of it (one implementation of that) before the next.

   Compiled with -ffp-contract=off: every load is the same IEEE expression as in Python's math. */

#include <math.h>
#include <pthread.h>
#include <string.h>

#include <mujoco/mujoco.h>

typedef struct {
  int k;                       /* effectors */
  int weld;                    /* 1: 6 rows a grip (3 force, 3 moment); 0: 3 rows (force) */
  const int* eq_effector;      /* effector of each equality (neq) */
  const int* tendon_effector;  /* effector of each tendon's friction row, -1: none (ntendon) */
  int limited;                 /* 0: the loads are only measured */
  double limit_force;          /* N */
  double decay;                /* the overload's decay over one physics step, exp(-dt / memory) */
  double gain;                 /* memory (1 - decay), s: what one overloaded step adds */
  double threshold;            /* s: a grip breaks once its overload exceeds it */
  double* state;               /* (6, k): overload time, breaks, peak force, peak moment, force, moment */
  int* broken;                 /* out: the effectors that broke at the last step measured */
  int nbroken;                 /* out: how many */
} grips;

/* The moment a weld's rotational rows f (3) put on the hand: MuJoCo's rows are
   0.5 torquescale Im(neg(q2) (0, w) q1 relpose) of the angular velocity w, so for the planar
   grips of the scene (rotation axis and moment both along the wall's normal) the moment is
   0.5 torquescale |e0| |f|, e0 the scalar part of the orientation error neg(q2) q1 relpose.
   The grips are body welds (Scene: hand to hold). */
static double weld_moment(const mjModel* m, const mjData* d, int eq, const mjtNum* f) {
  const mjtNum* data = m->eq_data + eq * mjNEQDATA;
  mjtNum q1[4], q2[4], error[4];
  mju_mulQuat(q1, d->xquat + 4 * m->eq_obj1id[eq], data + 6);
  mju_negQuat(q2, d->xquat + 4 * m->eq_obj2id[eq]);
  mju_mulQuat(error, q2, q1);
  return 0.5 * data[10] * fabs(error[0]) * sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
}

/* The loads of the last step's constraint rows and the breaking rule; the number of breaks.
   MuJoCo orders the rows equality first (d->ne, one block per active grip), then friction
   (d->nf: the hands' moment tendons). */
int stick_measure(const mjModel* m, const mjData* d, grips* g) {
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
    int eq = d->efc_id[r], e = g->eq_effector[eq];
    force[e] = sqrt(f[r] * f[r] + f[r + 1] * f[r + 1] + f[r + 2] * f[r + 2]);
    if (g->weld) moment[e] = weld_moment(m, d, eq, f + r + 3);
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
      /* a leaky integrator of the time overloaded (grips.py): o <- decay o + gain [F > limit] */
      over[e] = g->decay * over[e] + (force[e] > g->limit_force ? g->gain : 0.0);
      if (over[e] > g->threshold) {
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

/* stick_steps of n simulations at once, on up to nthread threads (simulation i on thread
   i % nthread), each then finished by mj_step1 when finish and no grip of it broke (dm_control's
   legacy step); done[i] is the steps simulation i did (nstep, or fewer at a break). */
typedef struct {
  int first, stride, n, nstep, split, finish;
  const mjModel** m;
  mjData** d;
  grips** g;
  int* done;
} batch;

static void* run_batch(void* arg) {
  batch* b = (batch*)arg;
  for (int i = b->first; i < b->n; i += b->stride) {
    b->done[i] = stick_steps(b->m[i], b->d[i], b->g[i], b->nstep, b->split, NULL, NULL, NULL, 0, NULL, NULL);
    if (b->finish && b->done[i] == b->nstep && !(b->g[i] && b->g[i]->nbroken)) mj_step1(b->m[i], b->d[i]);
  }
  return NULL;
}

void stick_steps_batch(int n, const mjModel** m, mjData** d, grips** g, int nstep, int split, int finish,
                       int* done, int nthread) {
  enum { MAX_THREADS = 64 };
  if (nthread < 1) nthread = 1;
  if (nthread > MAX_THREADS) nthread = MAX_THREADS;
  if (nthread > n) nthread = n;
  batch work[MAX_THREADS];
  pthread_t threads[MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    work[t] = (batch){t, nthread, n, nstep, split, finish, m, d, g, done};
  }
  int started = 0;
  for (int t = 1; t < nthread; t++) {
    if (pthread_create(&threads[t], NULL, run_batch, &work[t]) != 0) break;
    started = t;
  }
  /* the caller's thread takes its own share, and any share a thread could not be started for */
  run_batch(&work[0]);
  for (int t = started + 1; t < nthread; t++) run_batch(&work[t]);
  for (int t = 1; t <= started; t++) pthread_join(threads[t], NULL);
}
