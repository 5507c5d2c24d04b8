"""The bearing capacity of a strip footing on a cohesionless, rigid-plastic (Mohr-Coulomb,
associated) layer: for a smooth footing by the method of characteristics (Sokolovskii's slip-line
method), the exact plastic collapse pressure for self-weight (N_gamma) or a surcharge (N_q) alone;
for a rough one, an upper bound of a wedge, log-spiral and block mechanism (below).

Plane strain, x from the footing's axis, z down, the footing on 0 <= x <= b of z = 0 (the half
x >= 0). Stresses compression positive: sigma_x, sigma_z = s (1 +- sin phi cos 2 psi),
tau_xz = s sin phi sin 2 psi, psi the angle from x to the major principal stress. Along the
characteristics dz/dx = tan(psi + e mu), e = +-1 and mu = pi/4 - phi/2:

    ds + 2 e s tan(phi) dpsi = gamma (dz + e tan(phi) dx)

The field has three zones: the passive Rankine zone under the free surface (psi = 0, s = (gamma z
+ q) / (1 - sin phi)), the fan centred at the footing's edge in which psi turns through pi/2,
and the zone under the smooth footing, where the surface condition is psi = pi/2 (no shear, the
major principal stress vertical) and sigma_z = s (1 + sin phi) is the contact pressure. The net is
marched from the Rankine zone's boundary through the fan to the footing (Euler steps with the
coefficients averaged over each segment, iterated). With either gamma or q zero the problem has no
length of its own, so the net is built once and scaled until its last line reaches the axis.

``N_gamma`` of a smooth footing is what the self-weight footing is compared with
(docs/footing_self_weight.md); Prandtl's N_q (analysis.bearing_factor_nq) is the same net without
weight, and checks it (tests/test_bearing.py).
"""
import math

import numpy as np


def _interior(p1, p2, tphi, mu, gamma, iterations=6):
    """The node where the e = +1 characteristic through p1 meets the e = -1 one through p2
    (each p: x, z, s, psi); the segments' directions and coefficients at their mean values."""
    x1, z1, s1, a1 = p1
    x2, z2, s2, a2 = p2
    s, psi = 0.5 * (s1 + s2), 0.5 * (a1 + a2)
    for _ in range(iterations):
        d1, d2 = 0.5 * (a1 + psi) + mu, 0.5 * (a2 + psi) - mu
        # p1 + u (cos d1, sin d1) = p2 + v (cos d2, sin d2)
        det = -math.cos(d1) * math.sin(d2) + math.sin(d1) * math.cos(d2)
        u = (-(x2 - x1) * math.sin(d2) + (z2 - z1) * math.cos(d2)) / det
        x, z = x1 + u * math.cos(d1), z1 + u * math.sin(d1)
        m1, m2 = tphi * (s1 + s), tphi * (s2 + s)  # 2 tan(phi) times the segments' mean s
        r1 = s1 + m1 * a1 + gamma * (z - z1 + tphi * (x - x1))
        r2 = s2 - m2 * a2 + gamma * (z - z2 - tphi * (x - x2))
        psi = (r1 - r2) / (m1 + m2)  # s + m1 psi = r1, s - m2 psi = r2
        s = r1 - m1 * psi
    return x, z, s, psi


def _surface(p2, tphi, mu, gamma):
    """The node where the e = -1 characteristic through p2 meets the footing (z = 0, psi = pi/2)."""
    x2, z2, s2, a2 = p2
    d2 = 0.5 * (a2 + math.pi / 2) - mu
    x = x2 - z2 / math.tan(d2)
    turn = math.pi / 2 - a2
    s = (s2 * (1 + tphi * turn) + gamma * (-z2 - tphi * (x - x2))) / (1 - tphi * turn)
    return x, 0.0, s, math.pi / 2


def smooth_footing_net(phi_deg, gamma, q, fan=48, growth=0.05, start=1e-6):
    """The characteristic net of a smooth footing with its edge at x = 0 (footing on x <= 0):
    ``fan`` + 1 rays of the fan, and e = -1 lines from the Rankine zone's boundary at distances
    from start to 1 from the edge, each ``growth`` farther than the one before (relatively): the
    field near the edge scales with the distance from it (no length of its own), so a geometric
    spacing resolves it alike everywhere. Returns (nodes {(i, j): (x, z, s, psi)}, the footing's
    nodes from the edge inward)."""
    phi = math.radians(phi_deg)
    tphi, mu, k = math.tan(phi), math.pi / 4 - phi / 2, math.sin(phi)
    nodes = {}
    lines = int(math.ceil(math.log(1 / start) / math.log1p(growth))) + 1
    distance = np.r_[0.0, np.geomspace(start, 1.0, lines)]
    for j, t in enumerate(distance):  # the Rankine zone's boundary, the e = +1 line from the edge
        x, z = t * math.cos(mu), t * math.sin(mu)
        nodes[0, j] = (x, z, (gamma * z + q) / (1 - k), 0.0)
    for i in range(1, fan + 1):  # the edge: the fan's rays meet there, s from the weightless fan
        psi = 0.5 * math.pi * i / fan
        nodes[i, 0] = (0.0, 0.0, q / (1 - k) * math.exp(2 * psi * tphi), psi)
    surface = [nodes[fan, 0]]
    for j in range(1, lines + 1):
        for i in range(1, fan + j):
            nodes[i, j] = _interior(nodes[i, j - 1], nodes[i - 1, j], tphi, mu, gamma)
        nodes[fan + j, j] = _surface(nodes[fan + j - 1, j], tphi, mu, gamma)
        surface.append(nodes[fan + j, j])
    return nodes, surface


def smooth_footing(phi_deg, half_width, gamma=0.0, q=0.0, fan=48, growth=0.05):
    """The collapse pressure of a smooth strip footing of width B = 2 half_width: (mean pressure
    q_ult, {"x": the footing's nodes' x from the axis, "pressure": sigma_z there, "outline": (m, 2)
    the plastic zone's boundary (x, y = -z) from the axis to the free surface}). Either gamma
    (N/m^3) or q (Pa) must be zero: the net is scaled to the footing."""
    if (gamma > 0) == (q > 0):
        raise ValueError("smooth_footing: give one of gamma and q (> 0), the other 0")
    nodes, surface = smooth_footing_net(phi_deg, gamma, q, fan, growth)
    scale = half_width / -surface[-1][0]  # lengths scale by it, and with weight the stresses too
    stress = scale if gamma > 0 else 1.0
    x = half_width + scale * np.array([n[0] for n in surface])
    sz = stress * np.array([n[2] for n in surface]) * (1 + math.sin(math.radians(phi_deg)))
    q_ult = float(np.sum(0.5 * (sz[1:] + sz[:-1]) * -np.diff(x)) / half_width)  # x from the edge (b) to the axis
    # the outer e = -1 line: from the axis back through the footing's zone and the fan to the
    # Rankine boundary, then straight up at mu to the free surface
    last = len(surface) - 1
    line = [nodes[i, last] for i in range(fan + last, -1, -1)]
    x0, z0 = line[-1][:2]
    mu = math.pi / 4 - math.radians(phi_deg) / 2
    pts = [(n[0], n[1]) for n in line] + [(x0 + z0 / math.tan(mu), 0.0)]
    outline = np.array([(half_width + scale * px, -scale * pz) for px, pz in pts])
    return q_ult, {"x": x, "pressure": sz, "outline": outline}


def ngamma_smooth(phi_deg, fan=48, growth=0.05):
    """N_gamma of a smooth strip footing: q_ult / (gamma B / 2)."""
    return smooth_footing(phi_deg, 1.0, gamma=1.0, fan=fan, growth=growth)[0]


def nq_smooth(phi_deg, fan=48, growth=0.05):
    """N_q of the same net without weight (Prandtl's exp(pi tan phi) tan^2(45 + phi/2))."""
    return smooth_footing(phi_deg, 1.0, q=1.0, fan=fan, growth=growth)[0]


# A rough footing: the exact field under self-weight holds a curved rigid wedge that the
# characteristics from the edge cannot reach (the fan at an edge without surcharge collapses onto
# the Rankine zone's boundary), so it is not marched here. A kinematic upper bound brackets it
# with the smooth footing's exact value below (any roughness only adds admissible fields).

def _slide_direction(base, toward, phi):
    """Unit velocity of a block that slides along a base (unit tangent) against stationary soil
    and dilates at phi away from it, toward the block (a point inside it)."""
    n = np.array([-base[1], base[0]])
    n = n if n @ toward > 0 else -n
    return math.cos(phi) * base + math.sin(phi) * n


def _next_velocity(v, direction, ray, into, phi):
    """The velocity |w| direction of the block beyond the interface ray (unit) from a block moving
    at v: the jump w - v is inclined at phi to the ray, opening toward into. None if no jump is."""
    m = np.array([-ray[1], ray[0]])
    m = m if m @ into > 0 else -m
    for sign in (1.0, -1.0):
        jump = math.cos(phi) * sign * ray + math.sin(phi) * m
        speed, opening = np.linalg.solve(np.column_stack([direction, -jump]), v)
        if speed >= 0 and opening >= 0:
            return speed * direction
    return None


def mechanism_outline(phi_deg, half_width, wedge_deg, fan_deg, blocks=200):
    """The points (x, z) of rough_mechanism's boundary with the stationary soil, from the wedge's
    apex on the axis to the free surface (None where the geometry does not close)."""
    phi, b, alpha = math.radians(phi_deg), half_width, math.radians(wedge_deg)
    if not (0 < wedge_deg < 90 and 0 < fan_deg < 180 - wedge_deg):  # the last ray under the surface
        return None
    turn = np.linspace(0.0, math.radians(fan_deg), blocks + 1)
    r = b / math.cos(alpha) * np.exp(turn * math.tan(phi))
    angle = math.pi - alpha - turn  # of the rays from the edge, from x toward z
    points = np.array([b, 0.0]) + r[:, None] * np.c_[np.cos(angle), np.sin(angle)]
    tangent = (points[-1] - points[-2]) / np.linalg.norm(points[-1] - points[-2])
    if tangent[1] >= 0:
        return None
    last = points[-1] - points[-1][1] / tangent[1] * tangent  # on the free surface
    return np.vstack([points, last]) if last[0] > b else None


def rough_mechanism(phi_deg, half_width, wedge_deg, fan_deg, gamma=0.0, q=0.0, blocks=200):
    """The mean pressure of the upper bound of one mechanism under a rough strip footing (the
    axis at x = 0, z down): a rigid wedge moving down with the footing, its sides at wedge_deg to
    the base; a log-spiral zone centred at the edge turning through fan_deg, as ``blocks``
    rigid slices; a last block up to the free surface along the spiral's tangent. Without
    cohesion an associated flow dissipates nothing, so the footing's power is the work of lifting
    the soil and the surcharge. inf where the geometry does not close."""
    phi, b = math.radians(phi_deg), half_width
    points = mechanism_outline(phi_deg, half_width, wedge_deg, fan_deg, blocks)
    if points is None:
        return math.inf
    edge = np.array([b, 0.0])
    v = np.array([0.0, 1.0])  # the wedge's velocity, the footing's
    power = gamma * 0.5 * b * points[0][1] * v[1]  # gravity's work on the wedge (z down)
    for p0, p1 in zip(points[:-1], points[1:]):
        base = (p1 - p0) / np.linalg.norm(p1 - p0)
        centre = (edge + p0 + p1) / 3
        ray = (p0 - edge) / np.linalg.norm(p0 - edge)
        v = _next_velocity(v, _slide_direction(base, centre - p0, phi), ray,
                           centre - edge - ((centre - edge) @ ray) * ray, phi)
        if v is None:
            return math.inf
        a, c = p0 - edge, p1 - edge  # the slice's area: half the cross product (numpy 2 drops np.cross in 2D)
        power += gamma * 0.5 * abs(a[0] * c[1] - a[1] * c[0]) * v[1]
    power += q * (points[-1][0] - b) * v[1]  # the surcharge beside the footing
    return -power / b


def rough_upper_bound(phi_deg, half_width, gamma=0.0, q=0.0, blocks=200):
    """(the least mean pressure over the wedge and fan angles of rough_mechanism, the wedge's angle
    and the fan's, degrees): an upper bound of a rough footing's collapse pressure. Prandtl's
    geometry (45 + phi/2 and 90 degrees) starts the search; without weight it is exact (N_q)."""
    from scipy.optimize import minimize

    def mean_pressure(x):
        return rough_mechanism(phi_deg, half_width, x[0], x[1], gamma, q, blocks)

    res = minimize(mean_pressure, [45.0 + phi_deg / 2, 90.0], method="Nelder-Mead",
                   options={"xatol": 1e-4, "fatol": 1e-9 * mean_pressure([45.0 + phi_deg / 2, 90.0])})
    return float(res.fun), float(res.x[0]), float(res.x[1])


def ngamma_rough_upper(phi_deg, blocks=200):
    """An upper bound of N_gamma of a rough strip footing (rough_upper_bound without surcharge)."""
    return rough_upper_bound(phi_deg, 1.0, gamma=1.0, blocks=blocks)[0]
