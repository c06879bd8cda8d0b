"""Numba kernels of one position-based dynamics substep (single-threaded; run processes for parallelism).

Every kernel is Jacobi-style (reads positions, returns corrections), so `dpi/sim/reference.py`, the
plain NumPy implementation of the same functions, computes the same numbers. Lengths in metres.
Shapes: p (N, 3) float64; neighbour lists in CSR form: start (N + 1,), index (K,), self
excluded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

POLY6 = 315.0 / (64.0 * math.pi)
REACH = 2  # cells radius / REACH wide: 42% fewer candidates than REACH = 1 (in the scenes as fast or faster)
SPIKY = -45.0 / math.pi
# `neighbors` keeps a table of cell starts up to this many cells (more: binary search of sorted keys)
TABLE_CELLS_PER_PARTICLE, TABLE_CELLS_MIN = 64, 32768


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
    """Pairs closer than `radius` from a cell grid. -> start (N + 1,), index (K,).

    Cells of side radius / REACH get a linear key with z fastest, so the 2 REACH + 1 cells of a row
    are one run of the particles sorted by key: (2 REACH + 1)^2 runs per particle, found in a table of
    cell starts (or by binary search when the particles spread over too many cells for a table). No
    hashing, no duplicate cells, no per-particle allocation.
    """
    n = p.shape[0]
    start = np.zeros(n + 1, np.int64)
    if n == 0:
        return start, np.zeros(0, np.int64)
    cells = np.floor(p * (REACH / radius)).astype(np.int64)
    low = np.empty(3, np.int64)
    dims = np.empty(3, np.int64)
    for a in range(3):  # REACH empty cells of padding on each side keep neighbour keys distinct
        low[a] = cells[:, a].min() - REACH
        dims[a] = cells[:, a].max() - low[a] + REACH + 1
    keys = np.empty(n, np.int64)
    for i in range(n):
        keys[i] = ((cells[i, 0] - low[0]) * dims[1] + cells[i, 1] - low[1]) * dims[2] + cells[i, 2] - low[2]
    cell_count = dims[0] * dims[1] * dims[2]
    dense = cell_count <= TABLE_CELLS_PER_PARTICLE * n + TABLE_CELLS_MIN
    if dense:  # a table of cell starts: a row's range in O(1) (a counting sort, stable)
        cell_start = np.zeros(cell_count + 1, np.int64)
        for i in range(n):
            cell_start[keys[i] + 1] += 1
        for c in range(cell_count):
            cell_start[c + 1] += cell_start[c]
        fill = cell_start[:-1].copy()
        order = np.empty(n, np.int64)
        for i in range(n):
            order[fill[keys[i]]] = i
            fill[keys[i]] += 1
        sorted_keys = keys[:0]
    else:  # particles spread far apart: sort the keys, binary-search the rows
        order = np.argsort(keys, kind="mergesort")
        sorted_keys = keys[order]
        cell_start = keys[:0]
    sorted_p = np.empty((n, 3))  # candidates read in cell order: contiguous memory
    for k in range(n):
        sorted_p[k] = p[order[k]]
    capacity = 48 * n
    while True:  # dense clumps overflow the buffer: retry with a larger one
        index = np.empty(capacity, np.int64)
        if _fill_pairs(p, radius * radius, keys, dims, dense, cell_start, sorted_keys, order, sorted_p, start, index):
            return start, index[: start[n]]
        capacity *= 2


@njit(cache=True)
def _fill_pairs(p, r2, keys, dims, dense, cell_start, sorted_keys, order, sorted_p, start, index) -> bool:
    """`neighbors`' pair loop; False when `index` is too small."""
    m = 0
    for i in range(p.shape[0]):
        x, y, z = p[i, 0], p[i, 1], p[i, 2]
        for dx in range(-REACH, REACH + 1):
            for dy in range(-REACH, REACH + 1):
                row = keys[i] + (dx * dims[1] + dy) * dims[2]
                if dense:
                    first, last = cell_start[row - REACH], cell_start[row + REACH + 1]
                else:
                    first, last = _lower_bound(sorted_keys, row - REACH), _lower_bound(sorted_keys, row + REACH + 1)
                for k in range(first, last):
                    d0, d1, d2 = x - sorted_p[k, 0], y - sorted_p[k, 1], z - sorted_p[k, 2]
                    j = order[k]
                    if d0 * d0 + d1 * d1 + d2 * d2 < r2 and j != i:
                        if m == index.shape[0]:
                            return False
                        index[m] = j
                        m += 1
        start[i + 1] = m
    return True


@njit(cache=True)
def _lower_bound(values: np.ndarray, key: int) -> int:
    """First position in sorted `values` whose value is >= key."""
    lo, hi = 0, values.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if values[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def density_delta(p, start, index, fluid, inv_mass, h, rho0, relaxation, cohesion, corr_k, corr_dq):
    """PBF position corrections (Macklin & Mueller 2013): the multipliers
    lambda_i = -C_i / (sum_k |grad_k C_i|^2 + eps), C_i = rho_i / rho0 - 1 where positive and
    `cohesion` times that where negative (0: no pull between particles, 1: full), then
    dp_i = sum_j (lambda_i + lambda_j + s_corr) grad W_ij / rho0 with the artificial pressure s_corr.
    Solid neighbours count in a fluid particle's density, and a solid particle takes the reaction of
    its fluid neighbours' corrections, scaled by its inverse mass (the fluid's pressure on a body:
    buoyancy). The kernel values of each pair are computed once, in the multipliers' pass."""
    grad = np.empty(index.shape[0])  # |grad W_ij| / r_ij per pair
    corr = np.empty(index.shape[0])  # s_corr per pair
    lam = _density_lambdas(p, start, index, fluid, h, rho0, relaxation, cohesion, corr_k, corr_dq, grad, corr)
    dp = np.zeros((p.shape[0], 3))
    for i in range(p.shape[0]):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            if fluid[i]:
                weight = 1.0
            elif fluid[j]:
                weight = inv_mass[i]
            else:
                continue
            lam_j = lam[j] if fluid[j] else 0.0
            scale = weight * (lam[i] + lam_j + corr[k]) * grad[k] / rho0
            dp[i, 0] += scale * (p[i, 0] - p[j, 0])
            dp[i, 1] += scale * (p[i, 1] - p[j, 1])
            dp[i, 2] += scale * (p[i, 2] - p[j, 2])
    return dp


@njit(cache=True)
def _density_lambdas(p, start, index, fluid, h, rho0, relaxation, cohesion, corr_k, corr_dq, grad, corr):
    """The multipliers (N,), zero for solids; fills every pair's `grad` and `corr`."""
    n = p.shape[0]
    lam = np.zeros(n)
    h2, c6, cs = h * h, POLY6 / h**9, SPIKY / h**6
    w_dq = poly6((corr_dq * h) ** 2, h)
    for i in range(n):
        rho = poly6(0.0, h)
        gx = gy = gz = 0.0
        sum_grad2 = 0.0
        for k in range(start[i], start[i + 1]):
            j = index[k]
            dx, dy, dz = p[i, 0] - p[j, 0], p[i, 1] - p[j, 1], p[i, 2] - p[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            w = poly6_fast(r2, h2, c6)
            rho += w
            ratio = w / w_dq
            ratio2 = ratio * ratio
            corr[k] = -corr_k * ratio2 * ratio2
            grad[k] = spiky_scale(math.sqrt(r2), h, cs)
            scale = grad[k] / rho0
            gx += scale * dx
            gy += scale * dy
            gz += scale * dz
            sum_grad2 += scale * scale * r2
        if not fluid[i]:
            continue
        sum_grad2 += gx * gx + gy * gy + gz * gz
        c = rho / rho0 - 1.0
        if c < 0.0:
            c *= cohesion
        lam[i] = -c / (sum_grad2 + relaxation)
    return lam


@njit(cache=True)
def contact_candidates(start, index, fluid, body):
    """The neighbour pairs that can be contacts (different bodies, not both fluid), in CSR form: the
    contact constraint then loops over these few pairs in every iteration, not over all neighbours."""
    n = start.shape[0] - 1
    out_start = np.zeros(n + 1, np.int64)
    out_index = np.empty(index.shape[0], np.int64)
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = index[k]
            if not ((fluid[i] and fluid[j]) or body[i] == body[j]):
                out_index[m] = j
                m += 1
        out_start[i + 1] = m
    return out_start, out_index[:m]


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
def polar_rotation(a, quat, iterations=50, tolerance=1e-13):
    """The rotation R of the polar decomposition A = R S: the rotation maximising trace(R^T A),
    found by rotating `quat` (x, y, z, w; updated in place, the warm start) about
    sum_c r_c x a_c / |sum_c r_c . a_c| until that step is below `tolerance` radians (the iteration
    of Mueller et al. 2016). Always a rotation, also for flat or collinear clusters; warm-started from
    the previous substep it converges in one or two steps, ~20x faster than an SVD.
    """
    r = np.empty((3, 3))
    for _ in range(iterations):
        _quat_to_matrix(quat, r)
        ox = oy = oz = 0.0
        dot = 0.0
        for c in range(3):
            ox += r[1, c] * a[2, c] - r[2, c] * a[1, c]
            oy += r[2, c] * a[0, c] - r[0, c] * a[2, c]
            oz += r[0, c] * a[1, c] - r[1, c] * a[0, c]
            dot += r[0, c] * a[0, c] + r[1, c] * a[1, c] + r[2, c] * a[2, c]
        scale = 1.0 / (abs(dot) + 1e-300)
        ox, oy, oz = ox * scale, oy * scale, oz * scale
        angle = math.sqrt(ox * ox + oy * oy + oz * oz)
        if angle < tolerance:
            break
        half = 0.5 * angle
        k = math.sin(half) / angle
        dx, dy, dz, dw = ox * k, oy * k, oz * k, math.cos(half)
        x, y, z, w = quat[0], quat[1], quat[2], quat[3]
        quat[0] = dw * x + dx * w + dy * z - dz * y  # quat <- step * quat
        quat[1] = dw * y - dx * z + dy * w + dz * x
        quat[2] = dw * z + dx * y - dy * x + dz * w
        quat[3] = dw * w - dx * x - dy * y - dz * z
        norm = math.sqrt(quat[0] ** 2 + quat[1] ** 2 + quat[2] ** 2 + quat[3] ** 2)
        for c in range(4):
            quat[c] /= norm
    _quat_to_matrix(quat, r)
    return r


@njit(cache=True)
def _quat_to_matrix(q, out):
    x, y, z, w = q[0], q[1], q[2], q[3]
    out[0, 0], out[0, 1], out[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    out[1, 0], out[1, 1], out[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    out[2, 0], out[2, 1], out[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)


@njit(cache=True)
def shape_match(p, group_start, group_index, group_rest, group_stiffness, group_quats):
    """Goal positions g = c + R q per group (Mueller et al. 2005); `group_quats` (G, 4) are each
    group's last rotation, the warm start of `polar_rotation` (updated in place).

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
        cx, cy, cz = _group_centre(p, group_index, a, b)
        m[:, :] = 0.0
        for k in range(a, b):
            i = group_index[k]
            d0, d1, d2 = p[i, 0] - cx, p[i, 1] - cy, p[i, 2] - cz
            for c in range(3):
                q = group_rest[k, c]
                m[0, c] += d0 * q
                m[1, c] += d1 * q
                m[2, c] += d2 * q
        rot = polar_rotation(m, group_quats[g])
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
def _group_centre(p, group_index, a, b):
    """Mean position of the members group_index[a:b]. -> (x, y, z)."""
    cx = cy = cz = 0.0
    for k in range(a, b):
        i = group_index[k]
        cx += p[i, 0]
        cy += p[i, 1]
        cz += p[i, 2]
    return cx / (b - a), cy / (b - a), cz / (b - a)


@njit(cache=True)
def plastic_creep(p, group_start, group_index, group_rest, rotations, threshold, creep):
    """Where a cluster's strain |R^T (p - c) - q| / |q| exceeds its threshold, its rest shape q moves
    by `creep` of the way to the current shape, is re-centred, and is scaled back to its volume
    (det of sum q q^T): plastic flow keeps the volume, so a squeezed body bulges instead of
    shrinking. Updates group_rest in place."""
    for g in range(group_start.shape[0] - 1):
        if creep[g] <= 0.0:
            continue
        a, b = group_start[g], group_start[g + 1]
        c0, c1, c2 = _group_centre(p, group_index, a, b)
        strain2 = rest2 = 0.0
        for k in range(a, b):
            i = group_index[k]
            d0, d1, d2 = p[i, 0] - c0, p[i, 1] - c1, p[i, 2] - c2
            for c in range(3):
                local = rotations[g, 0, c] * d0 + rotations[g, 1, c] * d1 + rotations[g, 2, c] * d2
                strain2 += (local - group_rest[k, c]) ** 2
                rest2 += group_rest[k, c] ** 2
        if math.sqrt(strain2 / max(rest2, 1e-12)) <= threshold[g]:
            continue
        volume = _second_moment_det(group_rest, a, b)
        m0 = m1 = m2 = 0.0
        for k in range(a, b):
            i = group_index[k]
            d0, d1, d2 = p[i, 0] - c0, p[i, 1] - c1, p[i, 2] - c2
            for c in range(3):
                local = rotations[g, 0, c] * d0 + rotations[g, 1, c] * d1 + rotations[g, 2, c] * d2
                group_rest[k, c] += creep[g] * (local - group_rest[k, c])
            m0 += group_rest[k, 0]
            m1 += group_rest[k, 1]
            m2 += group_rest[k, 2]
        m0, m1, m2 = m0 / (b - a), m1 / (b - a), m2 / (b - a)
        for k in range(a, b):
            group_rest[k, 0] -= m0
            group_rest[k, 1] -= m1
            group_rest[k, 2] -= m2
        new_volume = _second_moment_det(group_rest, a, b)
        if volume > 0.0 and new_volume > 0.0:
            scale = (volume / new_volume) ** (1.0 / 6.0)
            for k in range(a, b):
                for c in range(3):
                    group_rest[k, c] *= scale


@njit(cache=True)
def _second_moment_det(q, a, b):
    """det(sum_k q_k q_k^T) over rows a..b-1 of q: the squared volume measure of a cluster's shape."""
    m = np.zeros((3, 3))
    for k in range(a, b):
        for r in range(3):
            for c in range(3):
                m[r, c] += q[k, r] * q[k, c]
    return (
        m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
        - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
        + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
    )


@njit(cache=True)
def collide(p, previous, lower, upper, centres, rotations, half_extents, box_motion, margin, friction):
    """Project particles out of the container faces and the kinematic boxes (enlarged by `margin`), and
    damp their motion along the surface by `friction` (relative to a box's own motion).

    Each particle meets the faces, then box 0, box 1, ...; particles are independent, so the loops run
    box by box with the box's numbers held in locals.
    """
    n = p.shape[0]
    for a in range(3):
        for side in range(2):
            face = lower[a] if side == 0 else upper[a]
            if math.isnan(face):
                continue
            sign = 1.0 if side == 0 else -1.0
            for i in range(n):
                depth = (face + sign * margin - p[i, a]) * sign
                if depth > 0.0:
                    p[i, a] += sign * depth
                    for t in range(3):
                        if t != a:
                            p[i, t] -= friction * (p[i, t] - previous[i, t])
    for s in range(centres.shape[0]):
        _collide_box(p, previous, centres[s], rotations[s], half_extents[s], box_motion[s], margin, friction)
    return p


@njit(cache=True)
def _collide_box(p, previous, centre, rot, half, motion, margin, friction):
    """Particles inside the box (enlarged by `margin`) move out through the nearest face; their slip
    along that face relative to the box's motion is damped by `friction`."""
    c0, c1, c2 = centre[0], centre[1], centre[2]
    h0, h1, h2 = half[0] + margin, half[1] + margin, half[2] + margin
    for i in range(p.shape[0]):
        d0, d1, d2 = p[i, 0] - c0, p[i, 1] - c1, p[i, 2] - c2
        l0 = rot[0, 0] * d0 + rot[1, 0] * d1 + rot[2, 0] * d2  # R^T (p - c)
        g0 = h0 - abs(l0)
        if g0 <= 0.0:
            continue
        l1 = rot[0, 1] * d0 + rot[1, 1] * d1 + rot[2, 1] * d2
        g1 = h1 - abs(l1)
        if g1 <= 0.0:
            continue
        l2 = rot[0, 2] * d0 + rot[1, 2] * d1 + rot[2, 2] * d2
        g2 = h2 - abs(l2)
        if g2 <= 0.0:
            continue
        axis, push = (
            (0, g0 if l0 >= 0.0 else -g0)
            if g0 <= g1 and g0 <= g2
            else (1, g1 if l1 >= 0.0 else -g1)
            if g1 <= g2
            else (2, g2 if l2 >= 0.0 else -g2)
        )
        n0, n1, n2 = rot[0, axis], rot[1, axis], rot[2, axis]
        p[i, 0] += push * n0
        p[i, 1] += push * n1
        p[i, 2] += push * n2
        s0 = p[i, 0] - previous[i, 0] - motion[0]
        s1 = p[i, 1] - previous[i, 1] - motion[1]
        s2 = p[i, 2] - previous[i, 2] - motion[2]
        along = s0 * n0 + s1 * n1 + s2 * n2
        p[i, 0] -= friction * (s0 - along * n0)
        p[i, 1] -= friction * (s1 - along * n1)
        p[i, 2] -= friction * (s2 - along * n2)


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
