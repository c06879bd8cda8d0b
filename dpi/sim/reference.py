"""The substep kernels in plain NumPy: the oracle the tests compare the Numba kernels with.

Same signatures and results as `dpi/sim/kernels.py`; sums run in the same order (per receiver, over
neighbours sorted by index), so the two agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

POLY6 = 315.0 / (64.0 * math.pi)
SPIKY = -45.0 / math.pi


def poly6(r2, h):
    d = np.maximum(h * h - r2, 0.0)
    return (POLY6 / h**9) * d * d * d


def spiky_scale(r, h):
    safe = np.where((r < h) & (r > 1e-12), r, h)
    return np.where((r < h) & (r > 1e-12), (SPIKY / h**6) * (h - safe) * (h - safe) / safe, 0.0)


def neighbors(p, radius):
    pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
    gaps = p[pairs[:, 0]] - p[pairs[:, 1]]
    pairs = pairs[(gaps**2).sum(1) < radius * radius]
    receiver = np.concatenate([pairs[:, 0], pairs[:, 1]])
    sender = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.lexsort((sender, receiver))
    receiver, sender = receiver[order], sender[order]
    start = np.zeros(len(p) + 1, np.int64)
    np.cumsum(np.bincount(receiver, minlength=len(p)), out=start[1:])
    return start, sender.astype(np.int64)


def _pairs(start, index):
    receiver = np.repeat(np.arange(len(start) - 1), np.diff(start))
    return receiver, index


def _sum_per_receiver(values, receiver, n):
    out = np.zeros((n,) + values.shape[1:])
    np.add.at(out, receiver, values)
    return out


def _density_lambda(p, start, index, fluid, h, rho0, relaxation, cohesion):
    n = len(p)
    i, j = _pairs(start, index)
    d = p[i] - p[j]
    r2 = (d**2).sum(1)
    rho = poly6(0.0, h) + _sum_per_receiver(poly6(r2, h), i, n)
    scale = spiky_scale(np.sqrt(r2), h) / rho0
    grad_i = _sum_per_receiver(scale[:, None] * d, i, n)
    sum_grad2 = _sum_per_receiver(scale * scale * r2, i, n) + (grad_i**2).sum(1)
    c = rho / rho0 - 1.0
    c = np.where(c < 0.0, cohesion * c, c)
    return np.where(fluid, -c / (sum_grad2 + relaxation), 0.0)


def density_delta(p, start, index, fluid, inv_mass, h, rho0, relaxation, cohesion, corr_k, corr_dq):
    lam = _density_lambda(p, start, index, fluid, h, rho0, relaxation, cohesion)
    i, j = _pairs(start, index)
    d = p[i] - p[j]
    r2 = (d**2).sum(1)
    ratio = poly6(r2, h) / poly6((corr_dq * h) ** 2, h)
    s_corr = -corr_k * ratio**4
    lam_j = np.where(fluid[j], lam[j], 0.0)
    # fluid receivers: every pair; solid receivers: the reaction of fluid senders, by inverse mass
    weight = np.where(fluid[i], 1.0, np.where(fluid[j], inv_mass[i], 0.0))
    terms = (weight * (lam[i] + lam_j + s_corr) * spiky_scale(np.sqrt(r2), h) / rho0)[:, None] * d
    return _sum_per_receiver(terms, i, len(p))


def contact_candidates(start, index, fluid, body):
    i, j = _pairs(start, index)
    keep = ~(fluid[i] & fluid[j]) & (body[i] != body[j])
    out_start = np.zeros(len(start), np.int64)
    np.cumsum(np.bincount(i[keep], minlength=len(start) - 1), out=out_start[1:])
    return out_start, j[keep]


def contact_delta(p, start, index, fluid, body, inv_mass, distance):
    n = len(p)
    i, j = _pairs(start, index)
    d = p[i] - p[j]
    r = np.sqrt((d**2).sum(1))
    w = inv_mass[i] + inv_mass[j]
    active = ~(fluid[i] & fluid[j]) & (body[i] != body[j]) & (r < distance) & (r > 1e-12) & (w > 0)
    i, d, r, w = i[active], d[active], r[active], w[active]
    terms = ((inv_mass[i] / w) * (distance - r) / r)[:, None] * d
    return _sum_per_receiver(terms, i, n), np.bincount(i, minlength=n).astype(float)


def polar_rotation(a):
    u, _, vt = np.linalg.svd(a)
    r = u @ vt
    if np.linalg.det(r) < 0.0:
        u[:, 2] = -u[:, 2]
        r = u @ vt
    return r


def shape_match(p, group_start, group_index, group_rest, group_stiffness, group_quats):
    # group_quats (the kernel's warm start) is not needed: the SVD gives the rotation directly
    n, groups = len(p), len(group_start) - 1
    dp, count = np.zeros((n, 3)), np.zeros(n)
    goals, rotations = np.zeros((len(group_index), 3)), np.zeros((groups, 3, 3))
    for g in range(groups):
        members = slice(group_start[g], group_start[g + 1])
        points, rest = p[group_index[members]], group_rest[members]
        centre = points.mean(0)
        rotation = polar_rotation((points - centre).T @ rest)
        rotations[g] = rotation
        goals[members] = centre + rest @ rotation.T
        np.add.at(dp, group_index[members], group_stiffness[g] * (goals[members] - points))
        np.add.at(count, group_index[members], 1.0)
    return dp, count, goals, rotations


def plastic_creep(p, group_start, group_index, group_rest, rotations, threshold, creep):
    for g in range(len(group_start) - 1):
        if creep[g] <= 0:
            continue
        members = slice(group_start[g], group_start[g + 1])
        points = p[group_index[members]]
        local = (points - points.mean(0)) @ rotations[g]
        rest = group_rest[members]
        strain = np.sqrt(((local - rest) ** 2).sum() / max((rest**2).sum(), 1e-12))
        if strain > threshold[g]:
            volume = np.linalg.det(rest.T @ rest)
            rest = rest + creep[g] * (local - rest)
            rest = rest - rest.mean(0)
            new_volume = np.linalg.det(rest.T @ rest)
            if volume > 0 and new_volume > 0:  # plastic flow keeps the volume
                rest = rest * (volume / new_volume) ** (1 / 6)
            group_rest[members] = rest


def collide(p, previous, lower, upper, centres, rotations, half_extents, box_motion, margin, friction):
    p = p.copy()
    for a in range(3):
        for face, sign in ((lower[a], 1.0), (upper[a], -1.0)):
            if math.isnan(face):
                continue
            depth = (face + sign * margin - p[:, a]) * sign
            hit = depth > 0
            p[hit, a] += sign * depth[hit]
            for t in range(3):
                if t != a:
                    p[hit, t] -= friction * (p[hit, t] - previous[hit, t])
    for s in range(len(centres)):
        rotation = rotations[s]
        local = (p - centres[s]) @ rotation
        gap = half_extents[s] + margin - np.abs(local)
        inside = (gap > 0).all(1)
        if not inside.any():
            continue
        axis = np.argmin(np.where(gap > 0, gap, np.inf), axis=1)[inside]
        rows = np.nonzero(inside)[0]
        best = gap[rows, axis]
        local[rows, axis] += np.where(local[rows, axis] >= 0, best, -best)
        p[rows] = centres[s] + local[rows] @ rotation.T
        normal = rotation[:, axis].T
        slip = p[rows] - (previous[rows] + box_motion[s])
        slip -= (slip * normal).sum(1, keepdims=True) * normal
        p[rows] -= friction * slip
    return p


def xsph(v, p, start, index, fluid, h, viscosity):
    i, j = _pairs(start, index)
    keep = fluid[i] & fluid[j]
    i, j = i[keep], j[keep]
    d = p[i] - p[j]
    terms = viscosity * (v[j] - v[i]) * (poly6((d**2).sum(1), h) / poly6(0.0, h))[:, None]
    return v + _sum_per_receiver(terms, i, len(v))
