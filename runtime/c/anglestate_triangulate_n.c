/* Triangulation from n >= 3 bearings: runtime/pose_solver.py's solver in C99, with its
 * stopping rule, on the generated normal-equation terms of one bearing
 * (anglestate_bearing_normal_terms_kernel, derive/bearing_fit.py) summed in plain order
 * (see anglestate_triangulate_n.h and docs/triangulation-n.md). */
#include "anglestate_triangulate_n.h"

#include "anglestate_bearing_fit.h"
#include "anglestate_triangulation.h"

#define TN_ITERATIONS 50 /* pose_solver.MAX_ITERATIONS */
#define TN_CANDIDATES 4  /* triangulation.START_CANDIDATES */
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

/* The sums of the generated terms of the k bearings at pose, scaled (D N D, D g, D S D with
 * D = diag(ell, ell, 1)): returns the cost; H (unscaled) of each bearing in rows, N, g and
 * N - S (the Newton matrix) as upper triangles. */
static anglestate_real tn_normal(int k, const anglestate_real theta[], const anglestate_real w[],
                                 const anglestate_real flat[], const anglestate_real pose[3], anglestate_real ell,
                                 anglestate_real rows[], anglestate_real normal[6], anglestate_real gradient[3],
                                 anglestate_real newton[6])
{
    anglestate_real cost = ANGLESTATE_R(0.0), curvature[6];
    const anglestate_real six[6] = {ell * ell, ell * ell, ell, ell * ell, ell, ANGLESTATE_R(1.0)};
    int i, e;
    for (e = 0; e < 6; ++e) {
        normal[e] = curvature[e] = ANGLESTATE_R(0.0);
    }
    gradient[0] = gradient[1] = gradient[2] = ANGLESTATE_R(0.0);
    for (i = 0; i < k; ++i) {
        anglestate_real bearing, residual, term_cost, term_normal[6], term_gradient[3], term_curvature[6];
        anglestate_bearing_normal_terms_kernel(pose, &flat[2 * i], &theta[i], &w[i], &bearing, &residual,
                                               &rows[3 * i], &term_cost, term_normal, term_gradient, term_curvature);
        cost += term_cost;
        for (e = 0; e < 6; ++e) {
            normal[e] += term_normal[e];
            curvature[e] += term_curvature[e];
        }
        for (e = 0; e < 3; ++e) {
            gradient[e] += term_gradient[e];
        }
    }
    for (e = 0; e < 6; ++e) {
        normal[e] *= six[e];
        newton[e] = normal[e] - curvature[e] * six[e];
    }
    gradient[0] *= ell;
    gradient[1] *= ell;
    return cost;
}

/* pose_solver.solve on one row: nonzero on convergence, with the pose, H (rows) and the
 * scaled N there. total is the sum of the (relative) weights. */
static int tn_solve_pose(int k, const anglestate_real theta[], const anglestate_real w[], anglestate_real total,
                         const anglestate_real flat[], anglestate_real ell, const anglestate_real start[3],
                         anglestate_real pose[3], anglestate_real rows[], anglestate_real normal[6])
{
    anglestate_real base[3], step[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
    anglestate_real base_cost = ANGLESTATE_R(0.0), fraction = ANGLESTATE_R(1.0);
    int have_base = 0, iteration, i;
    for (i = 0; i < 3; ++i) {
        pose[i] = base[i] = start[i];
    }
    for (iteration = 0; iteration < TN_ITERATIONS; ++iteration) {
        anglestate_real gradient[3], newton_matrix[6], full[3], adj[6], det, moved;
        const anglestate_real cost = tn_normal(k, theta, w, flat, pose, ell, rows, normal, gradient, newton_matrix);
        if (!tn_finite(cost)) {
            return 0;
        }
        det = tn_solve(normal, gradient, full, adj);
        if (det > ANGLESTATE_R(0.0) && tn_finite(det)) {
            moved = anglestate_fabs(full[0] * gradient[0] + full[1] * gradient[1] + full[2] * gradient[2]);
            if (moved / total <= TN_STEP_TOLERANCE * TN_STEP_TOLERANCE) {
                return 1;
            }
        } else {
            moved = ANGLESTATE_REAL_MAX; /* no step: fails if accepted */
        }
        if (!have_base
            || cost <= base_cost * (ANGLESTATE_R(1.0) + TN_COST_SLACK)
                           + TN_COST_ROUNDING * anglestate_sqrt(base_cost * total) + TN_COST_FLOOR * total) {
            const anglestate_real *chosen = full;
            anglestate_real newton[3];
            if (!(det > ANGLESTATE_R(0.0) && tn_finite(det)) || !tn_finite(moved)) {
                return 0;
            }
            moved /= total;
            if (moved <= TN_NEWTON_BELOW * TN_NEWTON_BELOW) {
                const anglestate_real e00 = newton_matrix[0], e01 = newton_matrix[1], e11 = newton_matrix[3];
                if (e00 > ANGLESTATE_R(0.0) && e00 * e11 - e01 * e01 > ANGLESTATE_R(0.0)) {
                    anglestate_real eadj[6];
                    const anglestate_real edet = tn_solve(newton_matrix, gradient, newton, eadj);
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

/* The symmetric 3x3 (row-major) of upper-triangle entries of D N D, D = diag(ell, ell, 1),
 * unscaled and times factor: N factor. */
static void tn_full(const anglestate_real upper[6], anglestate_real ell, anglestate_real factor,
                    anglestate_real matrix[9])
{
    matrix[0] = upper[0] * factor / (ell * ell);
    matrix[1] = matrix[3] = upper[1] * factor / (ell * ell);
    matrix[2] = matrix[6] = upper[2] * factor / ell;
    matrix[4] = upper[3] * factor / (ell * ell);
    matrix[5] = matrix[7] = upper[4] * factor / ell;
    matrix[8] = upper[5] * factor;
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
    anglestate_real flat[2 * ANGLESTATE_MAX_LANDMARKS], rows[3 * ANGLESTATE_MAX_LANDMARKS];
    anglestate_real reference = ANGLESTATE_R(0.0), total = ANGLESTATE_R(0.0), scale, ell, normal[6], solved[3];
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
        if (information) { /* sum of w H^T H, the generated terms at the closed-form pose */
            anglestate_real upper[6] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0),
                                        ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
            for (i = 0; i < 3; ++i) {
                anglestate_real bearing, residual, row[3], cost, term[6], gradient[3], curvature[6];
                int e;
                anglestate_bearing_normal_terms_kernel(pose, &flat[2 * i], &theta[i], &w[i], &bearing, &residual, row,
                                                       &cost, term, gradient, curvature);
                for (e = 0; e < 6; ++e) {
                    upper[e] += term[e];
                }
            }
            tn_full(upper, ANGLESTATE_R(1.0), ANGLESTATE_R(1.0), information);
        }
        return ANGLESTATE_OK;
    }
    scale = tn_scale(n, landmarks);
    ell = anglestate_sqrt(scale);
    for (i = 0; i < k; ++i) {
        w[i] = w[i] / reference;
        total += w[i];
    }
    {
        int converged = 0;
        if (start) {
            converged = tn_solve_pose(k, theta, w, total, flat, ell, start, solved, rows, normal);
        }
        if (!converged) {
            anglestate_real closed[3];
            if (!tn_start(k, theta, flat, epsilon, closed)
                || !tn_solve_pose(k, theta, w, total, flat, ell, closed, solved, rows, normal)) {
                return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
            }
        }
    }
    { /* the refusals: relative GDOP^2 (equal weights), clearance, det */
        anglestate_real plain[6] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0),
                                    ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
        const anglestate_real zero[3] = {ANGLESTATE_R(0.0), ANGLESTATE_R(0.0), ANGLESTATE_R(0.0)};
        anglestate_real unused[3], adj[6], det, closeness = ANGLESTATE_R(0.0);
        for (i = 0; i < k; ++i) {
            const anglestate_real hx = rows[3 * i] * ell, hy = rows[3 * i + 1] * ell, hpsi = rows[3 * i + 2];
            const anglestate_real inverse_d2 = rows[3 * i] * rows[3 * i] + rows[3 * i + 1] * rows[3 * i + 1];
            plain[0] += hx * hx;
            plain[1] += hx * hy;
            plain[2] += hx * hpsi;
            plain[3] += hy * hy;
            plain[4] += hy * hpsi;
            plain[5] += hpsi * hpsi;
            closeness = inverse_d2 > closeness || inverse_d2 != inverse_d2 ? inverse_d2 : closeness;
        }
        det = tn_solve(plain, zero, unused, adj);
        if (!(det > ANGLESTATE_R(0.0)) || !((adj[0] + adj[3]) / det * epsilon < ANGLESTATE_R(1.0))) {
            return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
        }
        if (!(closeness * (TN_CLEARANCE * TN_CLEARANCE * scale) < ANGLESTATE_R(1.0))) {
            return tn_fail(ANGLESTATE_ERR_SINGULAR, n, pose, jacobian, information);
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
                    const anglestate_real row[3] = {rows[3 * i] * w[i], rows[3 * i + 1] * w[i], rows[3 * i + 2] * w[i]};
                    for (r = 0; r < 3; ++r) {
                        const anglestate_real value
                            = inverse[3 * r] * row[0] + inverse[3 * r + 1] * row[1] + inverse[3 * r + 2] * row[2];
                        jacobian[r * n + used[i]] = value;
                        bad |= !tn_finite(value);
                    }
                }
            }
            if (information) {
                tn_full(normal, ell, reference, information);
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
