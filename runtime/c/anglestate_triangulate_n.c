/* Triangulation from n >= 3 bearings: runtime/triangulation.py's _ml_pose_floats in C99
 * (see anglestate_triangulate_n.h and docs/triangulation-n.md). The sums run in the same
 * plain order as the Python floats path. */
#include "anglestate_triangulate_n.h"

#include "anglestate_pose_ekf.h"
#include "anglestate_triangulation.h"

#define TN_ITERATIONS 50 /* MAX_ITERATIONS */
#define TN_CANDIDATES 4  /* START_CANDIDATES */
#ifdef ANGLESTATE_USE_FLOAT
#define TN_STEP_TOLERANCE ANGLESTATE_R(1e-5) /* float rounding is ~1e-7 rad */
#define TN_COST_SLACK ANGLESTATE_R(1e-4)
#define TN_COST_ROUNDING ANGLESTATE_R(1e-6)
#define TN_COST_FLOOR ANGLESTATE_R(1e-12)
#define TN_MIN_FRACTION ANGLESTATE_R(9.5367431640625e-07) /* 2^-20 */
#define TN_CLEARANCE ANGLESTATE_R(1e-4)
#else
#define TN_STEP_TOLERANCE ANGLESTATE_R(1e-12) /* STEP_TOLERANCE */
#define TN_COST_SLACK ANGLESTATE_R(1e-10)     /* COST_SLACK */
#define TN_COST_ROUNDING ANGLESTATE_R(1e-14)  /* COST_ROUNDING */
#define TN_COST_FLOOR ANGLESTATE_R(1e-28)     /* COST_FLOOR */
#define TN_MIN_FRACTION ANGLESTATE_R(9.313225746154785e-10) /* 2^-30, MIN_FRACTION */
#define TN_CLEARANCE ANGLESTATE_R(1e-9)       /* LANDMARK_CLEARANCE */
#endif
#define TN_NEWTON_BELOW ANGLESTATE_R(1e-3) /* NEWTON_BELOW */

static int tn_finite(anglestate_real x)
{
    return x == x && x - x == ANGLESTATE_R(0.0);
}

/* The largest squared distance between two of the count landmarks (flat). */
static anglestate_real tn_scale(int count, const anglestate_real flat[])
{
    anglestate_real largest = ANGLESTATE_R(0.0);
    int i, j;
    for (i = 0; i < count; ++i) {
        for (j = i + 1; j < count; ++j) {
            const anglestate_real dx = flat[2 * i] - flat[2 * j], dy = flat[2 * i + 1] - flat[2 * j + 1];
            const anglestate_real gap = dx * dx + dy * dy;
            largest = gap > largest ? gap : largest;
        }
    }
    return largest;
}

/* x = A^-1 rhs for symmetric A = (n00 n01 n02 n11 n12 n22) by the adjugate; the adjugate
 * entries in adj, the determinant returned (x untouched when it is not positive). */
static anglestate_real tn_solve(const anglestate_real a[6], const anglestate_real g[3], anglestate_real x[3],
                                anglestate_real adj[6])
{
    const anglestate_real n00 = a[0], n01 = a[1], n02 = a[2], n11 = a[3], n12 = a[4], n22 = a[5];
    anglestate_real det;
    adj[0] = n11 * n22 - n12 * n12;
    adj[1] = n02 * n12 - n01 * n22;
    adj[2] = n01 * n12 - n02 * n11;
    adj[3] = n00 * n22 - n02 * n02;
    adj[4] = n01 * n02 - n00 * n12;
    adj[5] = n00 * n11 - n01 * n01;
    det = n00 * adj[0] + n01 * adj[1] + n02 * adj[2];
    if (det > ANGLESTATE_R(0.0) && tn_finite(det)) {
        x[0] = (adj[0] * g[0] + adj[1] * g[1] + adj[2] * g[2]) / det;
        x[1] = (adj[1] * g[0] + adj[3] * g[1] + adj[4] * g[2]) / det;
        x[2] = (adj[2] * g[0] + adj[4] * g[1] + adj[5] * g[2]) / det;
    }
    return det;
}

/* The closed form on three bearings with the runtime's row test: nonzero when regular,
 * with the pose and the relative reliability 1/|D| l^2. */
static int tn_triplet(const anglestate_real bearings[3], const anglestate_real points[6], anglestate_real epsilon,
                      anglestate_real pose[3], anglestate_real *relative)
{
    anglestate_real reliability, scale;
    int distinct;
    anglestate_triangulate_kernel(bearings, points, pose, &reliability);
    distinct = anglestate_distinct_landmarks(points, &scale);
    *relative = reliability * scale;
    return distinct && *relative * epsilon < ANGLESTATE_R(1.0) && tn_finite(pose[0]) && tn_finite(pose[1])
           && tn_finite(pose[2]);
}

/* _start_floats: the best of TN_CANDIDATES spread triplets; nonzero when one is regular. */
static int tn_start(int k, const anglestate_real theta[], const anglestate_real flat[], anglestate_real epsilon,
                    anglestate_real start[3])
{
    int order[ANGLESTATE_MAX_LANDMARKS];
    int i, j, found = 0;
    const int a = (k + 1) / 3, b = (2 * k + 1) / 3;
    anglestate_real best = ANGLESTATE_R(0.0);
    for (i = 0; i < k; ++i) { /* insertion sort by angle, stable as Python's sorted */
        int at = i;
        while (at > 0 && theta[order[at - 1]] > theta[i]) {
            order[at] = order[at - 1];
            --at;
        }
        order[at] = i;
    }
    for (j = 0; j < TN_CANDIDATES; ++j) {
        const int first = (j * k) / TN_CANDIDATES;
        const int picks[3] = {order[first % k], order[(first + a) % k], order[(first + b) % k]};
        anglestate_real bearings[3], points[6], pose[3], relative;
        for (i = 0; i < 3; ++i) {
            bearings[i] = theta[picks[i]];
            points[2 * i] = flat[2 * picks[i]];
            points[2 * i + 1] = flat[2 * picks[i] + 1];
        }
        if (tn_triplet(bearings, points, epsilon, pose, &relative) && (!found || relative < best)) {
            best = relative;
            start[0] = pose[0];
            start[1] = pose[1];
            start[2] = pose[2];
            found = 1;
        }
    }
    return found;
}

/* _normal_floats at pose: H~x, H~y, the cost, N~ entries, g and the curvature terms. */
static anglestate_real tn_normal(int k, const anglestate_real theta[], const anglestate_real w[],
                                 const anglestate_real flat[], const anglestate_real pose[3], anglestate_real ell,
                                 anglestate_real hxs[], anglestate_real hys[], anglestate_real normal[6],
                                 anglestate_real gradient[3], anglestate_real curvature[2])
{
    anglestate_real cost = ANGLESTATE_R(0.0);
    int i;
    for (i = 0; i < 6; ++i) {
        normal[i] = ANGLESTATE_R(0.0);
    }
    gradient[0] = gradient[1] = gradient[2] = curvature[0] = curvature[1] = ANGLESTATE_R(0.0);
    for (i = 0; i < k; ++i) {
        anglestate_real h, row[3];
        anglestate_bearing_to_landmark_kernel(pose, &flat[2 * i], &h, row);
        {
            const anglestate_real hx = row[0] * ell, hy = row[1] * ell;
            const anglestate_real r = anglestate_wrap_angle(theta[i] - h);
            const anglestate_real wx = w[i] * hx, wy = w[i] * hy, wr = w[i] * r;
            normal[0] += wx * hx;
            normal[1] += wx * hy;
            normal[2] -= wx;
            normal[3] += wy * hy;
            normal[4] -= wy;
            normal[5] += w[i];
            gradient[0] += wx * r;
            gradient[1] += wy * r;
            gradient[2] -= wr;
            curvature[0] += wr * (ANGLESTATE_R(-2.0) * hx * hy);
            curvature[1] += wr * (hx * hx - hy * hy);
            cost += wr * r;
            hxs[i] = hx;
            hys[i] = hy;
        }
    }
    return cost;
}

/* _gauss_newton_floats: nonzero on convergence, with the pose, H~ and N~ there. */
static int tn_gauss_newton(int k, const anglestate_real theta[], const anglestate_real w[],
                           const anglestate_real flat[], anglestate_real ell, const anglestate_real start[3],
                           anglestate_real pose[3], anglestate_real hxs[], anglestate_real hys[],
                           anglestate_real normal[6])
{
    anglestate_real base[3], step[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
    anglestate_real base_cost = ANGLESTATE_R(0.0), fraction = ANGLESTATE_R(1.0);
    int have_base = 0, iteration, i;
    for (i = 0; i < 3; ++i) {
        pose[i] = base[i] = start[i];
    }
    for (iteration = 0; iteration < TN_ITERATIONS; ++iteration) {
        anglestate_real gradient[3], curvature[2], full[3], adj[6], det, moved;
        const anglestate_real cost = tn_normal(k, theta, w, flat, pose, ell, hxs, hys, normal, gradient, curvature);
        if (!tn_finite(cost)) {
            return 0;
        }
        det = tn_solve(normal, gradient, full, adj);
        if (det > ANGLESTATE_R(0.0) && tn_finite(det)) {
            moved = anglestate_fabs(full[0] * gradient[0] + full[1] * gradient[1] + full[2] * gradient[2]);
            if (moved / normal[5] <= TN_STEP_TOLERANCE * TN_STEP_TOLERANCE) {
                return 1;
            }
        } else {
            moved = ANGLESTATE_REAL_MAX; /* no step: fails if accepted */
        }
        if (!have_base
            || cost <= base_cost * (ANGLESTATE_R(1.0) + TN_COST_SLACK)
                           + TN_COST_ROUNDING * anglestate_sqrt(base_cost * normal[5]) + TN_COST_FLOOR * normal[5]) {
            const anglestate_real *chosen = full;
            anglestate_real newton[3];
            if (!(det > ANGLESTATE_R(0.0) && tn_finite(det)) || !tn_finite(moved)) {
                return 0;
            }
            moved /= normal[5];
            if (moved <= TN_NEWTON_BELOW * TN_NEWTON_BELOW) {
                const anglestate_real e00 = normal[0] - curvature[0], e01 = normal[1] - curvature[1];
                const anglestate_real e11 = normal[3] + curvature[0];
                if (e00 > ANGLESTATE_R(0.0) && e00 * e11 - e01 * e01 > ANGLESTATE_R(0.0)) {
                    const anglestate_real e[6] = {e00, e01, normal[2], e11, normal[4], normal[5]};
                    anglestate_real eadj[6];
                    const anglestate_real edet = tn_solve(e, gradient, newton, eadj);
                    if (edet > ANGLESTATE_R(0.0) && tn_finite(edet)) {
                        chosen = newton;
                    }
                }
            }
            for (i = 0; i < 3; ++i) {
                base[i] = pose[i];
                step[i] = chosen[i];
            }
            base_cost = cost;
            have_base = 1;
            fraction = fraction * ANGLESTATE_R(2.0) < ANGLESTATE_R(1.0) ? fraction * ANGLESTATE_R(2.0)
                                                                        : ANGLESTATE_R(1.0);
        } else {
            fraction *= ANGLESTATE_R(0.5);
            if (fraction < TN_MIN_FRACTION) {
                return 0;
            }
        }
        pose[0] = base[0] + fraction * step[0] * ell;
        pose[1] = base[1] + fraction * step[1] * ell;
        pose[2] = base[2] + fraction * step[2];
    }
    return 0;
}

static int tn_fail(int status, int n, anglestate_real pose[3], anglestate_real jacobian[],
                   anglestate_real information[9])
{
    const anglestate_real nan = ANGLESTATE_R(0.0) / ANGLESTATE_R(0.0);
    int i;
    if (pose) {
        pose[0] = pose[1] = pose[2] = nan;
    }
    if (jacobian && n > 0 && n <= ANGLESTATE_MAX_LANDMARKS) {
        for (i = 0; i < 3 * n; ++i) {
            jacobian[i] = nan;
        }
    }
    if (information) {
        for (i = 0; i < 9; ++i) {
            information[i] = nan;
        }
    }
    return status;
}

int anglestate_triangulate_n(int n,
                             const anglestate_real bearings[],
                             const anglestate_real landmarks[],
                             const anglestate_real weights[],
                             const anglestate_real start[3],
                             anglestate_real epsilon,
                             anglestate_real pose[3],
                             anglestate_real jacobian[],
                             anglestate_real information[9])
{
    int used[ANGLESTATE_MAX_LANDMARKS];
    anglestate_real theta[ANGLESTATE_MAX_LANDMARKS], raw[ANGLESTATE_MAX_LANDMARKS], w[ANGLESTATE_MAX_LANDMARKS];
    anglestate_real flat[2 * ANGLESTATE_MAX_LANDMARKS], hxs[ANGLESTATE_MAX_LANDMARKS], hys[ANGLESTATE_MAX_LANDMARKS];
    anglestate_real reference = ANGLESTATE_R(0.0), scale, ell, normal[6], solved[3];
    int i, r, k = 0;
    if (n < 3 || n > ANGLESTATE_MAX_LANDMARKS || !bearings || !landmarks || !pose || !(epsilon > ANGLESTATE_R(0.0))
        || !tn_finite(epsilon)) {
        return tn_fail(ANGLESTATE_ERR_ARGUMENT, n, pose, jacobian, information);
    }
    for (i = 0; i < 2 * n; ++i) {
        if (!tn_finite(landmarks[i])) {
            return tn_fail(ANGLESTATE_ERR_NONFINITE, n, pose, jacobian, information);
        }
    }
    if (start && !(tn_finite(start[0]) && tn_finite(start[1]) && tn_finite(start[2]))) {
        return tn_fail(ANGLESTATE_ERR_NONFINITE, n, pose, jacobian, information);
    }
    for (i = 0; i < n; ++i) {
        const anglestate_real weight = weights ? weights[i] : ANGLESTATE_R(1.0);
        if (weights && !(weight >= ANGLESTATE_R(0.0))) {
            return tn_fail(ANGLESTATE_ERR_ARGUMENT, n, pose, jacobian, information);
        }
        if (!tn_finite(weight)) {
            return tn_fail(ANGLESTATE_ERR_NONFINITE, n, pose, jacobian, information);
        }
        if (bearings[i] >= -ANGLESTATE_MAX_ANGLE && bearings[i] <= ANGLESTATE_MAX_ANGLE && weight > ANGLESTATE_R(0.0)) {
            used[k] = i;
            raw[k] = bearings[i];
            theta[k] = anglestate_wrap_angle(bearings[i]);
            w[k] = weight;
            flat[2 * k] = landmarks[2 * i];
            flat[2 * k + 1] = landmarks[2 * i + 1];
            reference = weight > reference ? weight : reference;
            ++k;
        }
    }
    if (k < 3) {
        return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
    }
    if (jacobian) {
        for (i = 0; i < 3 * n; ++i) {
            jacobian[i] = ANGLESTATE_R(0.0);
        }
    }
    if (k == 3) {
        anglestate_real jac[9];
        if (anglestate_triangulate_with_jacobian_eps(raw, flat, epsilon, pose, jac) != ANGLESTATE_OK) {
            return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
        }
        if (jacobian) {
            for (r = 0; r < 3; ++r) {
                for (i = 0; i < 3; ++i) {
                    jacobian[r * n + used[i]] = jac[3 * r + i];
                }
            }
        }
        if (information) {
            for (i = 0; i < 9; ++i) {
                information[i] = ANGLESTATE_R(0.0);
            }
            for (i = 0; i < 3; ++i) {
                anglestate_real h, row[3];
                int a, b;
                anglestate_bearing_to_landmark_kernel(pose, &flat[2 * i], &h, row);
                for (a = 0; a < 3; ++a) {
                    for (b = 0; b < 3; ++b) {
                        information[3 * a + b] += w[i] * row[a] * row[b];
                    }
                }
            }
        }
        return ANGLESTATE_OK;
    }
    scale = tn_scale(n, landmarks);
    ell = anglestate_sqrt(scale);
    for (i = 0; i < k; ++i) {
        w[i] = w[i] / reference;
    }
    {
        int converged = 0;
        if (start) {
            converged = tn_gauss_newton(k, theta, w, flat, ell, start, solved, hxs, hys, normal);
        }
        if (!converged) {
            anglestate_real closed[3];
            if (!tn_start(k, theta, flat, epsilon, closed)
                || !tn_gauss_newton(k, theta, w, flat, ell, closed, solved, hxs, hys, normal)) {
                return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
            }
        }
    }
    { /* the singular tests: relative GDOP^2 (equal weights), clearance, det */
        anglestate_real plain[6] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0),
                                    ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
        const anglestate_real zero[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
        anglestate_real unused[3], adj[6], det;
        const anglestate_real clearance = TN_CLEARANCE * TN_CLEARANCE * scale;
        for (i = 0; i < k; ++i) {
            plain[0] += hxs[i] * hxs[i];
            plain[1] += hxs[i] * hys[i];
            plain[2] -= hxs[i];
            plain[3] += hys[i] * hys[i];
            plain[4] -= hys[i];
        }
        plain[5] = (anglestate_real)k;
        det = tn_solve(plain, zero, unused, adj);
        if (!(det > ANGLESTATE_R(0.0)) || !((adj[0] + adj[3]) / det * epsilon < ANGLESTATE_R(1.0))) {
            return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
        }
        for (i = 0; i < k; ++i) {
            const anglestate_real dx = flat[2 * i] - solved[0], dy = flat[2 * i + 1] - solved[1];
            if (!(dx * dx + dy * dy > clearance)) {
                return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
            }
        }
        det = tn_solve(normal, zero, unused, adj);
        if (!(det > ANGLESTATE_R(0.0))) {
            return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
        }
        {
            const anglestate_real c00 = adj[0] / det, c01 = adj[1] / det, c02 = adj[2] / det;
            const anglestate_real c11 = adj[3] / det, c12 = adj[4] / det, c22 = adj[5] / det;
            const anglestate_real inverse[9] = {c00 * ell * ell, c01 * ell * ell, c02 * ell,
                                                c01 * ell * ell, c11 * ell * ell, c12 * ell,
                                                c02 * ell,       c12 * ell,       c22};
            int bad = 0;
            if (jacobian) {
                for (i = 0; i < k; ++i) {
                    const anglestate_real row[3] = {hxs[i] / ell * w[i], hys[i] / ell * w[i], -w[i]};
                    for (r = 0; r < 3; ++r) {
                        const anglestate_real value
                            = inverse[3 * r] * row[0] + inverse[3 * r + 1] * row[1] + inverse[3 * r + 2] * row[2];
                        jacobian[r * n + used[i]] = value;
                        bad |= !tn_finite(value);
                    }
                }
            }
            if (information) {
                const anglestate_real n00 = normal[0] * reference, n01 = normal[1] * reference;
                const anglestate_real n02 = normal[2] * reference, n11 = normal[3] * reference;
                const anglestate_real n12 = normal[4] * reference, n22 = normal[5] * reference;
                information[0] = n00 / (ell * ell);
                information[1] = n01 / (ell * ell);
                information[2] = n02 / ell;
                information[3] = n01 / (ell * ell);
                information[4] = n11 / (ell * ell);
                information[5] = n12 / ell;
                information[6] = n02 / ell;
                information[7] = n12 / ell;
                information[8] = n22;
                for (i = 0; i < 9; ++i) {
                    bad |= !tn_finite(information[i]);
                }
            }
            if (bad) {
                return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
            }
        }
    }
    pose[0] = solved[0];
    pose[1] = solved[1];
    pose[2] = anglestate_wrap_angle(solved[2]);
    return ANGLESTATE_OK;
}
