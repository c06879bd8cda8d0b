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
    return POLY6 * d * d * d / h**9


@njit(cache=True)
def spiky_scale(r: float, h: float) -> float:
    """|grad W| / r, so that grad W = spiky_scale * (p_i - p_j)."""
    if r >= h or r <= 1e-12:
        return 0.0
    d = h - r
    return SPIKY * d * d / (h**6 * r)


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
    counts = np.zeros(n + 1, np.int64)
    found = np.empty(n, np.int64)
    lists = []
    r2 = radius * radius
    for i in range(n):
        m = 0
        seen = np.empty(27, np.int64)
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
                        d2 = 0.0
                        for a in range(3):
                            d2 += (p[i, a] - p[j, a]) ** 2
                        if d2 < r2:
                            found[m] = j
                            m += 1
        own = np.sort(found[:m])
        lists.append(own)
        counts[i + 1] = counts[i] + m
    index = np.empty(counts[n], np.int64)
    for i in range(n):
        index[counts[i]:counts[i + 1]] = lists[i]
    return counts, index


@njit(cache=True)
def _hash(x: int, y: int, z: int, size: int) -> int:
    return ((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) & (size - 1)


@njit(cache=True)
def density_lambda(p, start, index, fluid, h, rho0, relaxation, cohesion):
    """PBF multipliers: lambda_i = -C_i / (sum_k |grad_k C_i|^2 + eps), C_i = rho_i / rho0 - 1 where
    positive, `cohesion` times that where negative (0: no pull between particles, 1: full)."""
    n = p.shape[0]
    lam = np.zeros(n)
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
            rho += poly6(r2, h)
            scale = spiky_scale(math.sqrt(r2), h) / rho0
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
    for i in range(n):
        if not fluid[i]:
            continue
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            ratio = poly6(r2, h) / w_dq
            s_corr = -corr_k * ratio * ratio * ratio * ratio
            lam_j = lam[j] if fluid[j] else 0.0
            scale = (lam[i] + lam_j + s_corr) * spiky_scale(math.sqrt(r2), h) / rho0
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
    for g in range(groups):
        a, b = group_start[g], group_start[g + 1]
        centre = np.zeros(3)
        for k in range(a, b):
            centre += p[group_index[k]]
        centre /= b - a
        m = np.zeros((3, 3))
        for k in range(a, b):
            d = p[group_index[k]] - centre
            for r in range(3):
                for c in range(3):
                    m[r, c] += d[r] * group_rest[k, c]
        rot = polar_rotation(m)
        rotations[g] = rot
        for k in range(a, b):
            i = group_index[k]
            goal = centre + rot @ group_rest[k]
            goals[k] = goal
            dp[i] += group_stiffness[g] * (goal - p[i])
            count[i] += 1.0
    return dp, count, goals, rotations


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
    for i in range(v.shape[0]):
        if not fluid[i]:
            continue
        for k in range(start[i], start[i + 1]):
            j = index[k]
            if not fluid[j]:
                continue
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            weight = viscosity * poly6(dx * dx + dy * dy + dz * dz, h) / w0
            for a in range(3):
                out[i, a] += weight * (v[j, a] - v[i, a])
    return out
