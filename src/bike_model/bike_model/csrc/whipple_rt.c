/*
 * Runtime of the Whipple bicycle (bike_model.whipple): the constrained dynamics and a fixed-step
 * RK4 integrator, around the generated functions of whipple_gen.c (bike_model.whipple_codegen).
 * The same steps are written in Python in bike_model/whipple.py (the reference and fallback);
 * tests check that the two agree.
 *
 * Coordinates q[0..8] = q1..q9 and speeds u[0..8] (u = dq/dt), see whipple_derive.py.
 * Integrated state x[0..10] = q1..q8, u4, u6, u7 (q9 = 0: the rear contact stays on the ground;
 * x[4], the pitch, is solved from the holonomic constraint at every evaluation); x[11], x[12]:
 * the friction use F_lat / (mu N) the rear and front tyre transmit, the rigid-contact demand
 * lagged over the tyre's relaxation length sigma (time constant sigma / |v|).
 *
 * Unknowns of the constrained accelerations, z[0..16]: du/dt (9), the contact forces on the
 * wheels in N (rear x, y, z, front x, y, z), the drive torque (rear wheel on rear frame, about
 * C.y) and the steer torque (front frame on rear frame, about the steer axis):
 *
 *   M du - A^T lambda - e6 tau_drive - e7 tau_steer = f + e4 T_roll
 *   A du = -b
 *   drive row:  speed servo  rR (du5 + du6) = -vdot(v)      or  tau_drive = T_drive
 *   steer row:  steer motor  du7 = a u7 + b_m u_cmd  (Eq. 11) or  tau_steer = T_steer
 */
#include <math.h>
#include <string.h>

void wh_A(const double *p, const double *q, double *A);
void wh_dyn(const double *p, const double *q, const double *u, double *M, double *f, double *b);
void wh_hol(const double *p, const double *q, double *h, double *dh);
void wh_aux(const double *p, const double *q, double *aux);

enum {
    CFG_STEER_MODE, CFG_DRIVE_MODE, CFG_ROLL_TORQUE, CFG_STEER_TORQUE, CFG_DRIVE_TORQUE,
    CFG_STEER_CMD, CFG_MOTOR_A, CFG_MOTOR_B, CFG_V_CMD, CFG_DRIVE_TAU, CFG_MAX_ACCEL, CFG_MU,
    CFG_STEER_LIMIT, CFG_RATE_LIMIT, CFG_FRICTION_CHECK, CFG_LEAN_CHECK, CFG_RELAX, CFG_N
};

enum {
    OUT_STEPS, OUT_STATUS, OUT_FU_REAR, OUT_FU_FRONT, OUT_N_REAR, OUT_N_FRONT, OUT_LAT_REAR,
    OUT_LAT_FRONT, OUT_LONG_REAR, OUT_LONG_FRONT, OUT_STEER_TORQUE, OUT_DRIVE_TORQUE,
    OUT_DISTANCE, OUT_INPUT, OUT_VDOT, OUT_GRIP_MIN, OUT_RAW_REAR, OUT_RAW_FRONT, OUT_YAW_ACC, OUT_ROLL_ACC,
    OUT_N
};

enum { ST_OK = 0, ST_LEAN = 1, ST_SLIDE_REAR = 2, ST_SLIDE_FRONT = 3, ST_NUMERIC = 4 };

#define NZ 17
#define FU_LIFT_OFF 1.0e3

int wh_cfg_n(void) { return CFG_N; }
int wh_out_n(void) { return OUT_N; }

/* Gaussian elimination with partial pivoting; a (n x n, row-major) and x (rhs -> solution). */
static int solve(int n, double *a, double *x)
{
    for (int k = 0; k < n; ++k) {
        int piv = k;
        double best = fabs(a[k * n + k]);
        for (int i = k + 1; i < n; ++i) {
            double v = fabs(a[i * n + k]);
            if (v > best) { best = v; piv = i; }
        }
        if (!(best > 1e-300)) return -1;
        if (piv != k) {
            for (int j = 0; j < n; ++j) {
                double t = a[k * n + j]; a[k * n + j] = a[piv * n + j]; a[piv * n + j] = t;
            }
            double t = x[k]; x[k] = x[piv]; x[piv] = t;
        }
        double inv = 1.0 / a[k * n + k];
        for (int i = k + 1; i < n; ++i) {
            double fct = a[i * n + k] * inv;
            if (fct == 0.0) continue;
            for (int j = k + 1; j < n; ++j) a[i * n + j] -= fct * a[k * n + j];
            x[i] -= fct * x[k];
        }
    }
    for (int k = n - 1; k >= 0; --k) {
        double s = x[k];
        for (int j = k + 1; j < n; ++j) s -= a[k * n + j] * x[j];
        x[k] = s / a[k * n + k];
    }
    return 0;
}

/* Pitch q[4] from the holonomic constraint (Newton from the value in q[4]). */
int wh_pitch(const double *p, double *q)
{
    for (int it = 0; it < 30; ++it) {
        double h, dh;
        wh_hol(p, q, &h, &dh);
        if (!(fabs(dh) > 1e-12)) return -1;
        double step = h / dh;
        q[4] -= step;
        if (fabs(step) < 1e-14) return 0;
    }
    return -1;
}

/* Dependent speeds u1, u2, u3, u5, u8, u9 from u4, u6, u7 (A u = 0). A (6x9) out. */
int wh_speeds(const double *p, const double *q, double *u, double *A)
{
    static const int dep[6] = {0, 1, 2, 4, 7, 8};
    static const int ind[3] = {3, 5, 6};
    double a[36], r[6];
    wh_A(p, q, A);
    for (int k = 0; k < 6; ++k) {
        for (int j = 0; j < 6; ++j) a[k * 6 + j] = A[k * 9 + dep[j]];
        double s = 0.0;
        for (int j = 0; j < 3; ++j) s += A[k * 9 + ind[j]] * u[ind[j]];
        r[k] = -s;
    }
    if (solve(6, a, r)) return -1;
    for (int j = 0; j < 6; ++j) u[dep[j]] = r[j];
    return 0;
}

static double drive_vdot(const double *p, const double *cfg, const double *u)
{
    double v = -p[4] * (u[4] + u[5]);
    double vd = (cfg[CFG_V_CMD] - v) / cfg[CFG_DRIVE_TAU];
    double lim = cfg[CFG_MAX_ACCEL];
    return vd > lim ? lim : (vd < -lim ? -lim : vd);
}

/* Constrained accelerations and forces z[17] at (q, u) with u consistent (wh_speeds). */
int wh_accel(const double *p, const double *cfg, const double *q, const double *u,
             const double *A, double *z)
{
    double M[81], f[9], b[6];
    double a[NZ * NZ];
    wh_dyn(p, q, u, M, f, b);
    memset(a, 0, sizeof a);
    for (int i = 0; i < 9; ++i) {
        for (int j = 0; j < 9; ++j) a[i * NZ + j] = M[i * 9 + j];
        for (int k = 0; k < 6; ++k) a[i * NZ + 9 + k] = -A[k * 9 + i];
        z[i] = f[i];
    }
    a[5 * NZ + 15] = -1.0;
    a[6 * NZ + 16] = -1.0;
    z[3] += cfg[CFG_ROLL_TORQUE];
    for (int k = 0; k < 6; ++k) {
        for (int j = 0; j < 9; ++j) a[(9 + k) * NZ + j] = A[k * 9 + j];
        z[9 + k] = -b[k];
    }
    if (cfg[CFG_DRIVE_MODE] > 0.5) {
        a[15 * NZ + 4] = p[4];
        a[15 * NZ + 5] = p[4];
        z[15] = -drive_vdot(p, cfg, u);
    } else {
        a[15 * NZ + 15] = 1.0;
        z[15] = cfg[CFG_DRIVE_TORQUE];
    }
    if (cfg[CFG_STEER_MODE] > 0.5) {
        a[16 * NZ + 6] = 1.0;
        z[16] = cfg[CFG_MOTOR_A] * u[6] + cfg[CFG_MOTOR_B] * cfg[CFG_STEER_CMD];
    } else {
        a[16 * NZ + 16] = 1.0;
        z[16] = cfg[CFG_STEER_TORQUE];
    }
    return solve(NZ, a, z) ? -1 : 0;
}

/* Full evaluation at the integrated state x: q, u (consistent), z. dx[11] if not NULL. */
int wh_eval_state(const double *p, const double *cfg, const double *x, double *q, double *u,
                  double *z, double *dx)
{
    double A[54];
    for (int i = 0; i < 8; ++i) q[i] = x[i];
    q[8] = 0.0;
    if (wh_pitch(p, q)) return -1;
    memset(u, 0, 9 * sizeof(double));
    u[3] = x[8]; u[5] = x[9]; u[6] = x[10];
    if (wh_speeds(p, q, u, A)) return -1;
    if (wh_accel(p, cfg, q, u, A, z)) return -1;
    if (dx) {
        for (int i = 0; i < 8; ++i) dx[i] = u[i];
        dx[8] = z[3]; dx[9] = z[5]; dx[10] = z[6];
    }
    return 0;
}

/* Normal, lateral and longitudinal contact forces on both wheels (N, positive up / left of
 * nothing in particular: lateral along the wheel's horizontal axle direction). */
static void contact_split(const double *p, const double *q, const double *z, double *out,
                          double *grip_min)
{
    double aux[9];
    wh_aux(p, q, aux);
    *grip_min = aux[0] < aux[1] ? aux[0] : aux[1];
    double c3 = cos(q[2]), s3 = sin(q[2]);
    /* rear: heading A.x = (c3, s3, 0), axle direction in the ground plane A.y = (-s3, c3, 0) */
    out[OUT_N_REAR] = -z[11];
    out[OUT_LAT_REAR] = -s3 * z[9] + c3 * z[10];
    out[OUT_LONG_REAR] = c3 * z[9] + s3 * z[10];
    /* front: the horizontal part of the axle E.y */
    double ex = aux[2], ey = aux[3];
    double nrm = sqrt(ex * ex + ey * ey);
    double lx = ex / nrm, ly = ey / nrm;
    out[OUT_N_FRONT] = -z[14];
    out[OUT_LAT_FRONT] = lx * z[12] + ly * z[13];
    out[OUT_LONG_FRONT] = ly * z[12] - lx * z[13];
}

/* signed demand F_lat / (mu N); a lifted wheel (N <= 0) demands FU_LIFT_OFF */
static double friction_demand(double lat, double n, double mu)
{
    if (!(n > 0.0)) return lat < 0.0 ? -FU_LIFT_OFF : FU_LIFT_OFF;
    return lat / (mu * n);
}

/*
 * Advance n fixed steps of length h (x has 13 entries, see the top). dist[i] is added to the steer-rate command of step i
 * (may be NULL). u_out (9) gets the speeds of the last state evaluated. The contact forces are
 * evaluated at the start of every step and drive the tyre lag over it; the fall checks follow. Returns the number of steps taken; out[] as the enum above.
 */
int wh_advance(const double *p, double *cfg, double *x, int n, double h, const double *dist,
               double *out, double *u_out)
{
    double q[9], u[9], z[NZ], k1[11], k2[11], k3[11], k4[11], xs[11];
    double cmd = cfg[CFG_STEER_CMD];
    double lim = cfg[CFG_RATE_LIMIT];
    double fu_r = 0.0, fu_f = 0.0, raw_r = 0.0, raw_f = 0.0, grip = 0.0;
    double distance = 0.0;
    double input = cmd > lim ? lim : (cmd < -lim ? -lim : cmd);
    int status = ST_OK, i;
    for (i = 0; i <= n; ++i) {
        double in = cmd + (dist && i < n ? dist[i] : 0.0);
        in = in > lim ? lim : (in < -lim ? -lim : in);
        if (i < n) input = in;
        cfg[CFG_STEER_CMD] = in;
        if (wh_eval_state(p, cfg, x, q, u, z, k1)) { status = ST_NUMERIC; break; }
        x[4] = q[4];
        contact_split(p, q, z, out, &grip);
        out[OUT_STEER_TORQUE] = z[16];
        out[OUT_DRIVE_TORQUE] = z[15];
        out[OUT_GRIP_MIN] = grip;
        out[OUT_VDOT] = -p[4] * (z[4] + z[5]);
        out[OUT_YAW_ACC] = z[2];
        out[OUT_ROLL_ACC] = z[3];
        memcpy(u_out, u, 9 * sizeof(double));
        if (i == n) break;
        double dr = friction_demand(out[OUT_LAT_REAR], out[OUT_N_REAR], cfg[CFG_MU]);
        double df = friction_demand(out[OUT_LAT_FRONT], out[OUT_N_FRONT], cfg[CFG_MU]);
        if (fabs(dr) > raw_r) raw_r = fabs(dr);
        if (fabs(df) > raw_f) raw_f = fabs(df);
        double v0 = -p[4] * (u[4] + u[5]);
        double alpha = cfg[CFG_RELAX] > 0.0 ? 1.0 - exp(-fabs(v0) * h / cfg[CFG_RELAX]) : 1.0;
        x[11] += alpha * (dr - x[11]);
        x[12] += alpha * (df - x[12]);
        if (fabs(x[11]) > fu_r) fu_r = fabs(x[11]);
        if (fabs(x[12]) > fu_f) fu_f = fabs(x[12]);
        if (cfg[CFG_LEAN_CHECK] > 0.5 && grip <= 0.0) { status = ST_LEAN; break; }
        if (cfg[CFG_FRICTION_CHECK] > 0.5) {
            if (fabs(x[11]) > 1.0) { status = ST_SLIDE_REAR; break; }
            if (fabs(x[12]) > 1.0) { status = ST_SLIDE_FRONT; break; }
        }
        double v1 = -p[4] * (u[4] + u[5]);
        for (int j = 0; j < 11; ++j) xs[j] = x[j] + 0.5 * h * k1[j];
        if (wh_eval_state(p, cfg, xs, q, u, z, k2)) { status = ST_NUMERIC; break; }
        double v2 = -p[4] * (u[4] + u[5]);
        for (int j = 0; j < 11; ++j) xs[j] = x[j] + 0.5 * h * k2[j];
        if (wh_eval_state(p, cfg, xs, q, u, z, k3)) { status = ST_NUMERIC; break; }
        double v3 = -p[4] * (u[4] + u[5]);
        for (int j = 0; j < 11; ++j) xs[j] = x[j] + h * k3[j];
        if (wh_eval_state(p, cfg, xs, q, u, z, k4)) { status = ST_NUMERIC; break; }
        double v4 = -p[4] * (u[4] + u[5]);
        for (int j = 0; j < 11; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
        distance += h / 6.0 * (v1 + 2.0 * (v2 + v3) + v4);
        /* steer stop */
        double sl = cfg[CFG_STEER_LIMIT];
        if (x[6] > sl) { x[6] = sl; if (x[10] > 0.0) x[10] = 0.0; }
        else if (x[6] < -sl) { x[6] = -sl; if (x[10] < 0.0) x[10] = 0.0; }
    }
    cfg[CFG_STEER_CMD] = cmd;
    out[OUT_STEPS] = (double)(i < n ? i : n);
    out[OUT_STATUS] = (double)status;
    out[OUT_FU_REAR] = fu_r;
    out[OUT_FU_FRONT] = fu_f;
    out[OUT_RAW_REAR] = raw_r;
    out[OUT_RAW_FRONT] = raw_f;
    out[OUT_DISTANCE] = distance;
    out[OUT_INPUT] = input;
    return i < n ? i : n;
}
