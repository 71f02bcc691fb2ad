/* The neck-policy episodes' two hot loops in C (stick_mj/analysis/neck_episodes.py): NPRS's
   ranking of one shared sample set for every agent, and the ticks of the nprs-gd blend with the
   episode's reward.

   The CEM training scores ~1,000 agents x 200 ticks per generation; in numpy each tick is ~55
   calls on (B, 4) arrays, whose fixed cost per call, not the arithmetic, was most of the time.
   Here LANES agents side by side run their whole episode in vector registers, and the ranking
   takes LANES samples at a time. The maths is the planner's
   (stick_mj/planning/planner.py gd_local and Planner.target, loss.py Loss.descent,
   sampling.py Sampler._rank_shared) in float32 as the planner's float32 path computes it; only
   the order of a few sums and the sine and cosine differ, so the floats agree to rounding
   (tests/test_train.py holds the two to each other). Compiled with -ffp-contract=off. */

#include <math.h>

#define MAX_N 128    /* links of a two-arm couple: io_policy's MAX_LINKS (64) a chain, two chains */
#define MAX_T 2      /* targets: neck and hand (the reward's rows are neck, hand, COM) */
#define LANES 8      /* agents or samples side by side (one AVX register of floats) */

/* The planner's kinematics and update law for one rooting and one task (neck_episodes.py builds it). */
typedef struct {
  int n;                 /* links = joints */
  int t;                 /* targets; rows has t + 1 rows (the last one the COM) */
  const float* c;        /* (n, n): link angles theta = c q */
  const float* lengths;  /* (n) */
  const float* rows;     /* (t + 1, n): target vertices' rows on the link vectors, then the COM's */
  const float* own;      /* (t, n): the target rows restricted to their own chain (own_chain) */
  const float* lo_in;    /* (n): lo + LIMIT_TOLERANCE, where the end term is projected */
  const float* hi_in;    /* (n): hi - LIMIT_TOLERANCE */
  const float* lo;       /* (n): joint ranges */
  const float* hi;
  const float* max_step; /* (n): the per-tick dq clamp */
  float blend_power;     /* a = (1 + ticks)^-blend_power */
  float end_step;        /* the end term's norm */
  float com_x_gain;
  float com_y_gain;      /* divided by 1 + ticks (com_y_mode "decay") */
} kinematics;

/* The episode's reward terms (EpisodeConfig). */
typedef struct {
  double neck_weight, hand_weight, com_y_weight, com_x_weight, slack;
} reward_terms;

/* LANES agents side by side in GCC's vector types (AVX registers where the library is built
   with -mavx2, pairs of SSE ones otherwise): no operation is fused or reordered, so every lane
   computes the floats that scalar code would. */
typedef float vf __attribute__((vector_size(4 * LANES)));
typedef int vi __attribute__((vector_size(4 * LANES)));
typedef double vd __attribute__((vector_size(8 * LANES / 2)));  /* half the lanes */
typedef long long vl __attribute__((vector_size(8 * LANES / 2)));

static inline vf select_f(vi mask, vf yes, vf no) { return (vf)(((vi)yes & mask) | ((vi)no & ~mask)); }

static inline vf sqrt_f(vf x) {
#if defined(__AVX__) && LANES == 8
  return __builtin_ia32_sqrtps256(x);
#else
  vf out;
  for (int j = 0; j < LANES; j++) out[j] = sqrtf(x[j]);
  return out;
#endif
}

static inline vd sqrt_d(vd x) {
#if defined(__AVX__) && LANES == 8
  return __builtin_ia32_sqrtpd256(x);
#else
  vd out;
  for (int j = 0; j < LANES / 2; j++) out[j] = sqrt(x[j]);
  return out;
#endif
}

static inline vd abs_d(vd x) { return (vd)((vl)x & ((vl){0} + 0x7fffffffffffffffLL)); }

/* sine and cosine of every lane: Cody-Waite reduction by pi/2 in three parts and Cephes'
   minimax polynomials on [-pi/4, pi/4] (errors ~1 ulp for |x| < 8192, far beyond a pose's
   angles); libm's sinf and cosf take one float at a time. */
static inline void sincos_f(vf x, vf* s, vf* c) {
  const vf k = (x * 0.636619772367581343f + 12582912.0f) - 12582912.0f; /* nearest integer */
  const vi quadrant = __builtin_convertvector(k, vi) & 3;
  vf r = x - k * 1.5703125f;
  r = r - k * 4.837512969970703125e-4f;
  r = r - k * 7.54978995489188216e-8f;
  const vf z = r * r;
  const vf sp = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * r + r;
  const vf cp = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z
                - 0.5f * z + 1.0f;
  const vi odd = (quadrant & 1) != 0;
  const vf sin_q = select_f(odd, cp, sp), cos_q = select_f(odd, sp, cp);
  *s = select_f((quadrant & 2) != 0, -sin_q, sin_q);
  *c = select_f(((quadrant + 1) & 2) != 0, -cos_q, cos_q);
}

/* The lanes' state: every array is over links or rows. */
typedef struct {
  vf q[MAX_N], q_star[MAX_N];
  vf goal_x[MAX_T], goal_y[MAX_T], com_target_x;
  vf ex[MAX_N], ey[MAX_N], x[MAX_T + 1], y[MAX_T + 1];
} lanes;

/* Link vectors and the row points' offsets from the pivot of the lanes' poses. */
static inline void forward(const kinematics* k, lanes* a) {
  const int n = k->n;
  for (int l = 0; l < n; l++) {
    vf theta = {0.0f}, s, c;
    for (int i = 0; i < n; i++) theta += a->q[i] * k->c[l * n + i];
    sincos_f(theta, &s, &c);
    a->ex[l] = c * k->lengths[l];
    a->ey[l] = s * k->lengths[l];
  }
  for (int r = 0; r <= k->t; r++) {
    vf sx = {0.0f}, sy = {0.0f};
    for (int l = 0; l < n; l++) {
      sx += a->ex[l] * k->rows[r * n + l];
      sy += a->ey[l] * k->rows[r * n + l];
    }
    a->x[r] = sx;
    a->y[r] = sy;
  }
}

/* out_i = sum_l c_li v_l: the transpose of the angle matrix applied to v (row_vjp's last product). */
static inline void angles_transposed(const kinematics* k, const vf* v, vf* out) {
  const int n = k->n;
  for (int i = 0; i < n; i++) {
    vf sum = {0.0f};
    for (int l = 0; l < n; l++) sum += v[l] * k->c[l * n + i];
    out[i] = sum;
  }
}

/* One tick of the planner for the lanes at their forward kinematics: q <- clamp(q + clamp(dq)),
   dq = blend (q* - q) + (1 - blend) descent; com_y_gain is the tick's COM-y gain. */
static inline void tick(const kinematics* k, lanes* a, float blend, float com_y_gain) {
  const int n = k->n, t = k->t;
  vf v[MAX_N], u[MAX_N], w[MAX_N], norm = {0.0f};
  /* the end term: J^T (g - v) of every target on its own chain, projected at the limits, normalised */
  for (int l = 0; l < n; l++) {
    vf gx = {0.0f}, gy = {0.0f};
    for (int r = 0; r < t; r++) {
      gy += (a->goal_y[r] - a->y[r]) * k->own[r * n + l];
      gx += (a->goal_x[r] - a->x[r]) * k->own[r * n + l];
    }
    v[l] = a->ex[l] * gy - a->ey[l] * gx;
  }
  angles_transposed(k, v, u);
  const vf zero = {0.0f};
  for (int i = 0; i < n; i++) {
    vf ui = u[i];
    ui = select_f((a->q[i] <= k->lo_in[i]) & (ui < 0.0f), zero, ui);
    ui = select_f((a->q[i] >= k->hi_in[i]) & (ui > 0.0f), zero, ui);
    u[i] = ui;
    norm += ui * ui;
  }
  const vf root = sqrt_f(norm);
  const vf scale = k->end_step / select_f(root > 1e-12f, root, zero + 1e-12f);
  /* the COM terms: -com_x_gain d(c_x - x*)^2/dq - com_y_gain d c_y/dq */
  const float* com = k->rows + t * n;
  const vf gx = -2.0f * k->com_x_gain * (a->x[t] - a->com_target_x);
  for (int l = 0; l < n; l++) v[l] = a->ex[l] * (-com_y_gain * com[l]) - a->ey[l] * (gx * com[l]);
  angles_transposed(k, v, w);
  for (int i = 0; i < n; i++) {
    const float step = k->max_step[i];
    vf dq = blend * (a->q_star[i] - a->q[i]) + (1.0f - blend) * (u[i] * scale + w[i]);
    dq = select_f(dq < -step, zero - step, dq);
    dq = select_f(dq > step, zero + step, dq);
    vf qi = a->q[i] + dq;
    qi = select_f(qi < k->lo[i], zero + k->lo[i], qi);
    a->q[i] = select_f(qi > k->hi[i], zero + k->hi[i], qi);
  }
}

/* The reward terms of half the lanes (h: 0 or 1) at their forward kinematics, added to total;
   dn, dh the neck's and the hand's distances from their goals. */
static inline void reward(const reward_terms* rw, const lanes* a, int h, const vd* neck_x, const vd* neck_y,
                          const vd* hand_x, const vd* hand_y, const vd* com_x, vd* total, vd* dn, vd* dh) {
  vd x[3], y[3];
  for (int r = 0; r < 3; r++) {
    for (int j = 0; j < LANES / 2; j++) {
      x[r][j] = a->x[r][h * LANES / 2 + j];
      y[r][j] = a->y[r][h * LANES / 2 + j];
    }
  }
  vd ycom;
  for (int j = 0; j < LANES / 2; j++) ycom[j] = (float)rw->com_y_weight * a->y[2][h * LANES / 2 + j];
  const vd nx = x[0] - *neck_x, ny = y[0] - *neck_y, hx = x[1] - *hand_x, hy = y[1] - *hand_y;
  *dn = sqrt_d(nx * nx + ny * ny);
  *dh = sqrt_d(hx * hx + hy * hy);
  *total += rw->neck_weight * *dn + rw->hand_weight * *dh + ycom + rw->com_x_weight * abs_d(x[2] - *com_x);
}

/* Episodes of nagents agents from their poses q (nagents, n; the final poses on return) towards
   q_star, for ticks ticks; goal (nagents, t, 2) the planner's goals (neck first, hand last) and
   com_target_x (nagents) its COM-x target, in float32; neck_goal and hand_goal (nagents, 2) the
   reward's goals in float64. Out (nagents each): the summed penalty, the first tick (1-based)
   the hand was within slack (-1: never), the final neck and hand distances. Pivot at the origin;
   every agent's ticks start at 0 (just replanned). The rows are (neck, hand, COM): t = 2. */
void stick_neck_episodes(const kinematics* k, const reward_terms* rw, int nagents, int ticks, float* q,
                         const float* q_star, const float* goal, const float* com_target_x, const double* neck_goal,
                         const double* hand_goal, double* penalty, int* first, double* neck_distance,
                         double* hand_distance) {
  const int n = k->n, t = k->t;
  lanes a;
  for (int b0 = 0; b0 < nagents; b0 += LANES) {
    /* a short last group repeats its last agent in the spare lanes */
    int agent[LANES];
    for (int j = 0; j < LANES; j++) agent[j] = b0 + j < nagents ? b0 + j : nagents - 1;
    vd neck_x[2], neck_y[2], hand_x[2], hand_y[2], com_x[2];
    for (int j = 0; j < LANES; j++) {
      const int b = agent[j], h = j / (LANES / 2), jj = j % (LANES / 2);
      for (int i = 0; i < n; i++) {
        a.q[i][j] = q[b * n + i];
        a.q_star[i][j] = q_star[b * n + i];
      }
      for (int r = 0; r < t; r++) {
        a.goal_x[r][j] = goal[(b * t + r) * 2];
        a.goal_y[r][j] = goal[(b * t + r) * 2 + 1];
      }
      a.com_target_x[j] = com_target_x[b];
      neck_x[h][jj] = neck_goal[2 * b];
      neck_y[h][jj] = neck_goal[2 * b + 1];
      hand_x[h][jj] = hand_goal[2 * b];
      hand_y[h][jj] = hand_goal[2 * b + 1];
      com_x[h][jj] = 0.5 * hand_goal[2 * b];
    }
    vd total[2] = {{0.0}, {0.0}}, dn[2] = {{0.0}, {0.0}}, dh[2] = {{0.0}, {0.0}};
    vl reached[2] = {{0}, {0}};  /* the first tick within slack, 0: not yet */
    for (int i = 0; i <= ticks; i++) {
      forward(k, &a);
      if (i > 0) {  /* the reward of the pose tick i ended in */
        for (int h = 0; h < 2; h++) {
          reward(rw, &a, h, &neck_x[h], &neck_y[h], &hand_x[h], &hand_y[h], &com_x[h], &total[h], &dn[h], &dh[h]);
          const vl now = (reached[h] == 0) & (dh[h] < rw->slack);
          reached[h] = (reached[h] & ~now) | (((vl){0} + i) & now);
        }
      }
      if (i == ticks) break;
      const float ti = (float)i;
      tick(k, &a, powf(1.0f + ti, -k->blend_power), k->com_y_gain / (1.0f + ti));
    }
    for (int j = 0; j < LANES && b0 + j < nagents; j++) {
      const int b = b0 + j, h = j / (LANES / 2), jj = j % (LANES / 2);
      for (int i = 0; i < n; i++) q[b * n + i] = a.q[i][j];
      penalty[b] = total[h][jj];
      first[b] = reached[h][jj] ? (int)reached[h][jj] : -1;
      neck_distance[b] = dn[h][jj];
      hand_distance[b] = dh[h][jj];
    }
  }
}

/* NPRS's ranking (Sampler._rank_shared): for each of nagents agents the index of the sample
   of least cost

       |wcx_s + cb_b| + wcy_s + w_end sum_r |(x_rs, y_rs) - (gx_br, gy_br)|

   over nsamples shared samples: x, y (t, nsamples) the samples' target points from the stage's
   base, wcx, wcy (nsamples) their weighted COM terms, gx, gy (nagents, t) each agent's goals from
   its base, cb (nagents) its COM-x offset. The first of equal least costs, as numpy's argmin. */
void stick_rank_shared(int nsamples, int t, const float* x, const float* y, const float* wcx, const float* wcy,
                       int nagents, const float* gx, const float* gy, const float* cb, float w_end, long long* best) {
  const int whole = nsamples - nsamples % LANES;
  vi lane;
  for (int j = 0; j < LANES; j++) lane[j] = j;
  const vi sign = {0}, magnitude = sign + 0x7fffffff;
  for (int b = 0; b < nagents; b++) {
    vf least = {0.0f};
    least += INFINITY;
    vi at = sign - 1;
    const float c0 = cb[b];
    for (int s0 = 0; s0 < whole; s0 += LANES) {
      vf wx, wy;
      __builtin_memcpy(&wx, wcx + s0, sizeof wx);
      __builtin_memcpy(&wy, wcy + s0, sizeof wy);
      vf cost = (vf)((vi)(wx + c0) & magnitude) + wy;
      for (int r = 0; r < t; r++) {
        vf xs, ys;
        __builtin_memcpy(&xs, x + (long)r * nsamples + s0, sizeof xs);
        __builtin_memcpy(&ys, y + (long)r * nsamples + s0, sizeof ys);
        const vf dx = xs - gx[b * t + r], dy = ys - gy[b * t + r];
        cost += w_end * sqrt_f(dx * dx + dy * dy);
      }
      const vi better = cost < least;
      least = select_f(better, cost, least);
      at = (at & ~better) | ((lane + s0) & better);
    }
    float m = INFINITY;
    int first = -1;
    for (int j = 0; j < LANES; j++) {  /* the least cost, then the first sample that has it */
      if (least[j] < m || (least[j] == m && at[j] < first)) {
        m = least[j];
        first = at[j];
      }
    }
    for (int s = whole; s < nsamples; s++) {  /* the samples after the last whole group */
      float cost = fabsf(wcx[s] + c0) + wcy[s];
      for (int r = 0; r < t; r++) {
        const float dx = x[(long)r * nsamples + s] - gx[b * t + r], dy = y[(long)r * nsamples + s] - gy[b * t + r];
        cost += w_end * sqrtf(dx * dx + dy * dy);
      }
      if (cost < m) {
        m = cost;
        first = s;
      }
    }
    best[b] = first;
  }
}
