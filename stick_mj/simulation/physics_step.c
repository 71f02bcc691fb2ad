/* The physics step of every simulated body, in one call per control tick (stick_mj/simulation/physics_step.py).

   Python pays ~1 us for each call into MuJoCo and ~7 us for the grips' rule written over Python
   floats: more than an mj_step of a climber (~8 us). Here the substeps, their actuator targets and
   motor noise, the grips' loads and the breaking rule run in C; the call returns after the step at
   which a grip broke, so that Python lets go of it (one implementation of that) before the next.

   Compiled with -ffp-contract=off: every load is the same IEEE expression as in Python's math. */

#include <math.h>
#include <pthread.h>
#include <sched.h>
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

/* The breaking rule: a grip's overload over (s) after a physics step at force f; 1 when it breaks
   (its overload then starts afresh). A leaky integrator of the time overloaded (grips.py):
   o <- decay o + gain [f > limit]. */
static int overloaded(const grips* g, double* over, double f) {
  *over = g->decay * *over + (f > g->limit_force ? g->gain : 0.0);
  if (*over > g->threshold) {
    *over = 0.0;
    return 1;
  }
  return 0;
}

/* The breaking rule over recorded forces (rollouts): force (n, nstep, k) of n simulations that start
   from the overloads over0 (k); first (n, k): the step at which each grip first breaks, -1 never. */
void stick_first_breaks(const grips* g, int n, int nstep, const double* force, const double* over0, int* first) {
  int k = g->k;
  for (int i = 0; i < n; i++) {
    for (int e = 0; e < k; e++) {
      double over = over0[e];
      first[i * k + e] = -1;
      if (!g->limited) continue;
      for (int s = 0; s < nstep; s++) {
        if (overloaded(g, &over, force[(i * nstep + s) * k + e])) {
          first[i * k + e] = s;
          break;
        }
      }
    }
  }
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
    if (g->limited && overloaded(g, over + e, force[e])) {
      breaks[e] += 1.0;
      g->broken[n++] = e;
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

/* A suite environment's control step (tasks/climbing_physics.py, Physics.control_step): its
   action map, the physics step and the read of its observation's state, in one call. */
typedef struct {
  const mjModel* m;
  mjData* d;
  grips* g;                  /* NULL: no grip measured */
  const double* gain;        /* (nu) action -> target: gain clip(a, -1, 1) + mid + qpos[added] */
  const double* mid;         /* (nu) */
  const int* added;          /* (nu) the qpos address a target adds (an unbounded joint's angle), nq: none */
  const double* action;      /* (nu) the action */
  int ngather;
  const int* gather;         /* (ngather) what a step reads, as offsets from base ... */
  const double* base;        /* ... the start of the float64 span of d's buffer that holds it */
  double* gathered;          /* out (ngather) */
  int warnings[mjNWARNING];  /* out: the warning counts before the step */
  int finished;              /* out: 1 when the step ended here (mj_step1 done, no new warning, gathered) */
} control_io;

/* ctrl = the targets of io->action. The same expression as the Python of Physics.set_action:
   clip(a) by comparisons (NaN passes), then (gain a + mid) + angle. */
void stick_set_action(const control_io* io) {
  const mjModel* m = io->m;
  mjData* d = io->d;
  for (int j = 0; j < m->nu; j++) {
    double x = io->action[j];
    double a = x > 1.0 ? 1.0 : x < -1.0 ? -1.0 : x;
    double angle = io->added[j] < m->nq ? d->qpos[io->added[j]] : 0.0;
    d->ctrl[j] = io->gain[j] * a + io->mid[j] + angle;
  }
}

/* dm_control's legacy step of nstep physics steps (mj_step2, nstep - 1 mj_step, mj_step1) after
   io->action's targets (act 0: ctrl as it is), the grips' rule after each; then the state
   a step reads into gathered. Returns the steps done: fewer than nstep, or io->finished 0, when
   a grip broke (Python lets go and finishes the step) or a warning was raised (Python raises it). */
int stick_control_step(control_io* io, int act, int nstep) {
  mjData* d = io->d;
  for (int i = 0; i < mjNWARNING; i++) io->warnings[i] = d->warning[i].number;
  io->finished = 0;
  if (act) stick_set_action(io);
  int done = stick_steps(io->m, d, io->g, nstep, 1, NULL, NULL, NULL, 0, NULL, NULL);
  if (done < nstep || (io->g && io->g->nbroken)) return done;
  mj_step1(io->m, d);
  for (int i = 0; i < mjNWARNING; i++) {
    if (d->warning[i].number != io->warnings[i]) return done;
  }
  for (int i = 0; i < io->ngather; i++) io->gathered[i] = io->base[io->gather[i]];
  io->finished = 1;
  return done;
}

/* stick_steps of n simulations at once, on up to nthread threads (simulation i in share i % nthread),
   each then finished by mj_step1 when finish and no grip of it broke (dm_control's legacy step);
   done[i] is the steps simulation i did (nstep, or fewer at a break). The threads are a pool
   started on first use and kept (a thread started per call costs more than a climber's control
   step); a forked child starts its own. stick_steps_batch takes the first share on the calling
   thread and returns when all are done; stick_steps_batch_start hands every share to the pool and
   returns at once (the caller, e.g. Python with its lock released, does other work meanwhile:
   the simulations of the batch must not be touched), stick_steps_batch_wait waits for it. Each
   done[i] is written under the pool's lock as simulation i ends; stick_steps_batch_wait_one waits
   for one of them (done[] filled with -1 before the start), so that the caller takes up a finished
   simulation while the pool steps the others. */
typedef struct {
  int first, stride, n, nstep, split, finish;
  const mjModel** m;
  mjData** d;
  grips** g;
  int* done;
} batch;

enum { MAX_THREADS = 64, SPIN = 200 };

static struct {
  pthread_mutex_t lock;
  pthread_cond_t work, idle, ended;  /* ended: a simulation's done[i] was written */
  int started;      /* pool threads running (pool thread t = 1, 2, ... runs job[t]) */
  long generation;  /* counts the jobs handed out */
  int active;       /* pool threads taking part in the current job */
  int pending;      /* of them, still working */
  batch job[MAX_THREADS + 1];  /* job[0]: the caller's share (stick_steps_batch) */
} pool = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER,
           0, 0, 0, 0, {{0}}};

static void run_batch(const batch* b) {
  for (int i = b->first; i < b->n; i += b->stride) {
    int steps = stick_steps(b->m[i], b->d[i], b->g[i], b->nstep, b->split, NULL, NULL, NULL, 0, NULL, NULL);
    if (b->finish && steps == b->nstep && !(b->g[i] && b->g[i]->nbroken)) mj_step1(b->m[i], b->d[i]);
    pthread_mutex_lock(&pool.lock);
    __atomic_store_n(b->done + i, steps, __ATOMIC_RELEASE);
    pthread_cond_broadcast(&pool.ended);
    pthread_mutex_unlock(&pool.lock);
  }
}

static pthread_mutex_t calls = PTHREAD_MUTEX_INITIALIZER;  /* one batch at a time (callers on threads) */

static void* pool_thread(void* arg) {
  int share = (int)(long)arg;
  long seen = 0;
  pthread_mutex_lock(&pool.lock);
  for (;;) {
    while (pool.generation == seen) pthread_cond_wait(&pool.work, &pool.lock);
    seen = pool.generation;
    if (share > pool.active) continue;
    batch job = pool.job[share];
    pthread_mutex_unlock(&pool.lock);
    run_batch(&job);
    pthread_mutex_lock(&pool.lock);
    if (--pool.pending == 0) pthread_cond_signal(&pool.idle);
  }
  return NULL;
}

static void pool_after_fork(void) {
  /* the child has only the forking thread: no pool, fresh synchronisation */
  pthread_mutex_init(&calls, NULL);
  pthread_mutex_init(&pool.lock, NULL);
  pthread_cond_init(&pool.work, NULL);
  pthread_cond_init(&pool.idle, NULL);
  pthread_cond_init(&pool.ended, NULL);
  pool.started = 0;
  pool.generation = 0;
  pool.active = pool.pending = 0;
}

/* Hand the batch's shares to the pool (all of them, or all but job[0] when the caller takes it);
   called with `calls` held. The number of pool threads at work. */
static int hand_out(int n, const mjModel** m, mjData** d, grips** g, int nstep, int split, int finish, int* done,
                    int nthread, int caller) {
  static int fork_handler = 0;
  if (nthread < 1) nthread = 1;
  if (nthread > MAX_THREADS) nthread = MAX_THREADS;
  if (nthread > n) nthread = n;
  int wanted = caller ? nthread - 1 : nthread;
  pthread_mutex_lock(&pool.lock);
  if (!fork_handler) fork_handler = pthread_atfork(NULL, NULL, pool_after_fork) == 0;
  while (pool.started < wanted) {
    pthread_t thread;
    if (pthread_create(&thread, NULL, pool_thread, (void*)(long)(pool.started + 1)) != 0) break;
    pthread_detach(thread);
    pool.started++;
  }
  int helpers = pool.started < wanted ? pool.started : wanted;
  int shares = helpers + (caller || !helpers);  /* no pool thread at all: the caller does it all */
  for (int t = 0; t < shares; t++) {
    /* share t to the caller's job[0] (caller) or pool thread t + 1 */
    int slot = caller || !helpers ? t : t + 1;
    pool.job[slot] = (batch){t, shares, n, nstep, split, finish, m, d, g, done};
  }
  pool.active = helpers;
  pool.pending = helpers;
  pool.generation++;
  pthread_cond_broadcast(&pool.work);
  pthread_mutex_unlock(&pool.lock);
  return helpers;
}

static void wait_pool(void) {
  pthread_mutex_lock(&pool.lock);
  while (pool.pending > 0) pthread_cond_wait(&pool.idle, &pool.lock);
  pthread_mutex_unlock(&pool.lock);
}

void stick_steps_batch(int n, const mjModel** m, mjData** d, grips** g, int nstep, int split, int finish,
                       int* done, int nthread) {
  if (n < 1) return;
  pthread_mutex_lock(&calls);
  hand_out(n, m, d, g, nstep, split, finish, done, nthread, 1);
  run_batch(&pool.job[0]);  /* the caller's own share */
  wait_pool();
  pthread_mutex_unlock(&calls);
}

/* 1: the batch was handed to the pool (call stick_steps_batch_wait); 0: it is already done (n < 1,
   or no pool thread could be started: done here). */
int stick_steps_batch_start(int n, const mjModel** m, mjData** d, grips** g, int nstep, int split, int finish,
                            int* done, int nthread) {
  if (n < 1) return 0;
  pthread_mutex_lock(&calls);
  if (!hand_out(n, m, d, g, nstep, split, finish, done, nthread, 0)) {
    run_batch(&pool.job[0]);
    pthread_mutex_unlock(&calls);
    return 0;
  }
  return 1;
}

void stick_steps_batch_wait(void) {
  wait_pool();
  pthread_mutex_unlock(&calls);
}

/* After stick_steps_batch_start (and before stick_steps_batch_wait): wait until simulation i of
   the batch whose done[] was filled with -1 has ended. */
void stick_steps_batch_wait_one(const int* done, int i) {
  /* usually it has ended, or soon will (a simulation's step is tens of microseconds): a look
     without the lock, a short spin, and only then sleep (a wake-up costs a time slice on a busy host) */
  for (int spin = 0; spin < SPIN; spin++) {
    if (__atomic_load_n(done + i, __ATOMIC_ACQUIRE) >= 0) return;
    sched_yield();
  }
  pthread_mutex_lock(&pool.lock);
  while (done[i] < 0) pthread_cond_wait(&pool.ended, &pool.lock);
  pthread_mutex_unlock(&pool.lock);
}
