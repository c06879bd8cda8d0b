"""Numba kernels of one position-based dynamics substep (single-threaded; run processes for parallelism).

Every kernel is Jacobi-style (reads positions, returns corrections), so `dpi/sim/reference.py`, the
plain NumPy implementation of the same functions, computes the same numbers. Lengths in metres.
Shapes: p (N, 3) float64; neighbour lists in CSR form: start (N + 1,), index (K,), each particle's
neighbours sorted by index, self excluded.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

POLY6 = 315.0 / (64.0 * math.pi)
SPIKY = -45.0 / math.pi


@njit(cache=True)
def poly6(r2: float, h: float) -> float:
    if r2 >= h * h:
        return 0.0
    d = h * h - r2
    return (POLY6 / h**9) * d * d * d


@njit(cache=True)
def poly6_fast(r2: float, h2: float, coefficient: float) -> float:
    """poly6 with h^2 and POLY6 / h^9 precomputed (the hot loops' form)."""
    if r2 >= h2:
        return 0.0
    d = h2 - r2
    return coefficient * d * d * d


@njit(cache=True)
def spiky_scale(r: float, h: float, coefficient: float) -> float:
    """|grad W| / r, so that grad W = spiky_scale * (p_i - p_j); coefficient = SPIKY / h^6."""
    if r >= h or r <= 1e-12:
        return 0.0
    d = h - r
    return coefficient * d * d / r


@njit(cache=True)
def neighbors(p: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs closer than `radius` from a hashed cell grid. -> start (N + 1,), index (K,)."""
    n = p.shape[0]
    size = 1
    while size < 2 * n:
        size *= 2
    cells = np.floor(p / radius).astype(np.int64)
    keys = np.empty(n, np.int64)
    for i in range(n):
        keys[i] = _hash(cells[i, 0], cells[i, 1], cells[i, 2], size)
    order = np.argsort(keys, kind="mergesort")
    bucket_start = np.full(size, -1, np.int64)
    bucket_end = np.full(size, -1, np.int64)
    for k in range(n):
        key = keys[order[k]]
        if bucket_start[key] < 0:
            bucket_start[key] = k
        bucket_end[key] = k + 1
    start = np.zeros(n + 1, np.int64)
    capacity = 64 * n
    index = np.empty(capacity, np.int64)
    r2 = radius * radius
    seen = np.empty(27, np.int64)
    for i in range(n):
        m = start[i]
        s = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    key = _hash(cells[i, 0] + dx, cells[i, 1] + dy, cells[i, 2] + dz, size)
                    duplicate = False
                    for t in range(s):
                        if seen[t] == key:
                            duplicate = True
                    if duplicate or bucket_start[key] < 0:
                        continue
                    seen[s] = key
                    s += 1
                    for k in range(bucket_start[key], bucket_end[key]):
                        j = order[k]
                        if j == i:
                            continue
                        d0, d1, d2 = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
                        if d0 * d0 + d1 * d1 + d2 * d2 < r2:
                            if m == capacity:  # dense clumps: grow the buffer
                                grown = np.empty(2 * capacity, np.int64)
                                grown[:capacity] = index
                                index, capacity = grown, 2 * capacity
                            index[m] = j
                            m += 1
        index[start[i]:m] = np.sort(index[start[i]:m])
        start[i + 1] = m
    return start, index[: start[n]].copy()


@njit(cache=True)
def _hash(x: int, y: int, z: int, size: int) -> int:
    return ((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) & (size - 1)


@njit(cache=True)
def density_lambda(p, start, index, fluid, h, rho0, relaxation, cohesion):
    """PBF multipliers: lambda_i = -C_i / (sum_k |grad_k C_i|^2 + eps), C_i = rho_i / rho0 - 1 where
    positive, `cohesion` times that where negative (0: no pull between particles, 1: full)."""
    n = p.shape[0]
    lam = np.zeros(n)
    h2, c6, cs = h * h, POLY6 / h**9, SPIKY / h**6
    for i in range(n):
        if not fluid[i]:
            continue
        rho = poly6(0.0, h)
        gx = gy = gz = 0.0
        sum_grad2 = 0.0
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            rho += poly6_fast(r2, h2, c6)
            scale = spiky_scale(math.sqrt(r2), h, cs) / rho0
            gx += scale * dx
            gy += scale * dy
            gz += scale * dz
            sum_grad2 += scale * scale * r2
        sum_grad2 += gx * gx + gy * gy + gz * gz
        c = rho / rho0 - 1.0
        if c < 0.0:
            c *= cohesion
        lam[i] = -c / (sum_grad2 + relaxation)
    return lam


@njit(cache=True)
def density_delta(p, lam, start, index, fluid, h, rho0, corr_k, corr_dq):
    """PBF position corrections of fluid particles, with the artificial pressure term s_corr."""
    n = p.shape[0]
    dp = np.zeros((n, 3))
    w_dq = poly6((corr_dq * h) ** 2, h)
    h2, c6, cs = h * h, POLY6 / h**9, SPIKY / h**6
    for i in range(n):
        if not fluid[i]:
            continue
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            ratio = poly6_fast(r2, h2, c6) / w_dq
            s_corr = -corr_k * ratio * ratio * ratio * ratio
            lam_j = lam[j] if fluid[j] else 0.0
            scale = (lam[i] + lam_j + s_corr) * spiky_scale(math.sqrt(r2), h, cs) / rho0
            dp[i, 0] += scale * dx
            dp[i, 1] += scale * dy
            dp[i, 2] += scale * dz
    return dp


@njit(cache=True)
def contact_delta(p, start, index, fluid, body, inv_mass, distance):
    """Pairs of particles of different bodies (not both fluid) pushed apart to `distance`.
    -> corrections (N, 3) and how many constraints touched each particle (N,)."""
    n = p.shape[0]
    dp = np.zeros((n, 3))
    count = np.zeros(n)
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            if (fluid[i] and fluid[j]) or body[i] == body[j]:
                continue
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            w = inv_mass[i] + inv_mass[j]
            if r >= distance or r <= 1e-12 or w == 0.0:
                continue
            scale = (inv_mass[i] / w) * (distance - r) / r
            dp[i, 0] += scale * dx
            dp[i, 1] += scale * dy
            dp[i, 2] += scale * dz
            count[i] += 1.0
    return dp, count


@njit(cache=True)
def polar_rotation(a):
    """The rotation of the polar decomposition A = R S, from the SVD (stable for flat clusters)."""
    u, _, vt = np.linalg.svd(a)
    r = u @ vt
    if np.linalg.det(r) < 0.0:
        u[:, 2] = -u[:, 2]
        r = u @ vt
    return r


@njit(cache=True)
def shape_match(p, group_start, group_index, group_rest, group_stiffness):
    """Goal positions g = c + R q per group (Mueller et al. 2005).

    -> corrections (N, 3) summed over groups, counts (N,), goals (M, 3), rotations (G, 3, 3).
    """
    n = p.shape[0]
    groups = group_start.shape[0] - 1
    dp = np.zeros((n, 3))
    count = np.zeros(n)
    goals = np.zeros((group_index.shape[0], 3))
    rotations = np.zeros((groups, 3, 3))
    m = np.zeros((3, 3))
    for g in range(groups):
        a, b = group_start[g], group_start[g + 1]
        cx = cy = cz = 0.0
        for k in range(a, b):
            i = group_index[k]
            cx += p[i, 0]
            cy += p[i, 1]
            cz += p[i, 2]
        cx /= b - a
        cy /= b - a
        cz /= b - a
        m[:, :] = 0.0
        for k in range(a, b):
            i = group_index[k]
            d0, d1, d2 = p[i, 0] - cx, p[i, 1] - cy, p[i, 2] - cz
            for c in range(3):
                q = group_rest[k, c]
                m[0, c] += d0 * q
                m[1, c] += d1 * q
                m[2, c] += d2 * q
        rot = polar_rotation(m)
        rotations[g] = rot
        s = group_stiffness[g]
        for k in range(a, b):
            i = group_index[k]
            q0, q1, q2 = group_rest[k, 0], group_rest[k, 1], group_rest[k, 2]
            goals[k, 0] = cx + rot[0, 0] * q0 + rot[0, 1] * q1 + rot[0, 2] * q2
            goals[k, 1] = cy + rot[1, 0] * q0 + rot[1, 1] * q1 + rot[1, 2] * q2
            goals[k, 2] = cz + rot[2, 0] * q0 + rot[2, 1] * q1 + rot[2, 2] * q2
            for c in range(3):
                dp[i, c] += s * (goals[k, c] - p[i, c])
            count[i] += 1.0
    return dp, count, goals, rotations


@njit(cache=True)
def plastic_creep(p, group_start, group_index, group_rest, rotations, threshold, creep):
    """Where a cluster's strain |R^T (p - c) - q| / |q| exceeds its threshold, its rest shape q moves
    by `creep` of the way to the current shape (then is re-centred). Updates group_rest in place."""
    for g in range(group_start.shape[0] - 1):
        if creep[g] <= 0.0:
            continue
        a, b = group_start[g], group_start[g + 1]
        centre = np.zeros(3)
        for k in range(a, b):
            centre += p[group_index[k]]
        centre /= b - a
        local = np.zeros((b - a, 3))
        strain2 = rest2 = 0.0
        for k in range(a, b):
            d = p[group_index[k]] - centre
            for c in range(3):
                local[k - a, c] = rotations[g, 0, c] * d[0] + rotations[g, 1, c] * d[1] + rotations[g, 2, c] * d[2]
                strain2 += (local[k - a, c] - group_rest[k, c]) ** 2
                rest2 += group_rest[k, c] ** 2
        if math.sqrt(strain2 / max(rest2, 1e-12)) <= threshold[g]:
            continue
        mean = np.zeros(3)
        for k in range(a, b):
            for c in range(3):
                group_rest[k, c] += creep[g] * (local[k - a, c] - group_rest[k, c])
                mean[c] += group_rest[k, c]
        mean /= b - a
        for k in range(a, b):
            for c in range(3):
                group_rest[k, c] -= mean[c]


@njit(cache=True)
def collide(p, previous, lower, upper, centres, rotations, half_extents, box_motion, margin, friction):
    """Project particles out of the container faces and the kinematic boxes (enlarged by `margin`), and
    damp their motion along the surface by `friction` (relative to a box's own motion)."""
    n = p.shape[0]
    for i in range(n):
        for a in range(3):
            for side in range(2):
                face = lower[a] if side == 0 else upper[a]
                if math.isnan(face):
                    continue
                sign = 1.0 if side == 0 else -1.0
                depth = (face + sign * margin - p[i, a]) * sign
                if depth > 0.0:
                    p[i, a] += sign * depth
                    for t in range(3):
                        if t != a:
                            p[i, t] -= friction * (p[i, t] - previous[i, t])
        for s in range(centres.shape[0]):
            rot = rotations[s]
            local = rot.T @ (p[i] - centres[s])
            best, axis = 1e30, -1
            for a in range(3):
                gap = half_extents[s, a] + margin - abs(local[a])
                if gap <= 0.0:
                    axis = -2
                    break
                if gap < best:
                    best, axis = gap, a
            if axis < 0:
                continue
            local[axis] += best if local[axis] >= 0.0 else -best
            moved = previous[i] + box_motion[s]
            p[i] = centres[s] + rot @ local
            normal = np.ascontiguousarray(rot[:, axis])
            slip = p[i] - moved
            slip -= (slip @ normal) * normal
            p[i] -= friction * slip
    return p


@njit(cache=True)
def xsph(v, p, start, index, fluid, h, viscosity):
    """XSPH viscosity: v_i += c sum_j (v_j - v_i) W_ij / W_0 over fluid neighbours."""
    out = v.copy()
    w0 = poly6(0.0, h)
    h2, c6 = h * h, POLY6 / h**9
    for i in range(v.shape[0]):
        if not fluid[i]:
            continue
        for k in range(start[i], start[i + 1]):
            j = index[k]
            if not fluid[j]:
                continue
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            weight = viscosity * poly6_fast(dx * dx + dy * dy + dz * dz, h2, c6) / w0
            for a in range(3):
                out[i, a] += weight * (v[j, a] - v[i, a])
    return out
