"""Sampled robots for the Monte Carlo study: one perturbed arm per (seed, i), always physical.

    dists = parse_distributions({"mass_rel": [-0.2, 0.2], ...})   # PerturbationError if bad
    sample = sample_robot(TABLE2_ARM, dists, seed, i)                # a pure function
    sample.robot, sample.payload_kg, sample.friction_factors, sample.tau_ext_factors,
    sample.tau_ext_phase_offset_rad, sample.ic_offset_rad, sample.drawn, sample.perturbation_size

Every perturbation is uniform on a range [low, high] (`DISTRIBUTIONS`, a range of [0, 0] switches
it off). Sample i draws its standard uniforms from numpy's PCG64 seeded with
SeedSequence([seed, i]), always all of them in one fixed order (`draw_names`), so that sample i
is the same whatever the ranges or the number of samples, and a range only maps them.

    mass_rel_<k>          link k's mass x (1 + u)                          (low > -1)
    com_rel_<k>           link k's centre of mass (in its frame) x (1 + u)
    inertia_rel_<k>_<a>   link k's second moment of mass along axis a in {x, y, z}
                          (sigma_x = (Iyy + Izz - Ixx) / 2, ...) x (1 + u); the principal
                          moments follow from them (Ixx = sigma_y + sigma_z, ...), so every
                          draw keeps the triangle inequality and positive moments (low > -1)
    payload_kg            a payload at the tool point, the `ee` link's mass (a small solid
                          sphere: plant.urdf.PAYLOAD_RADIUS_M) (low >= 0)
    friction_rel_<j>      joint j's Coulomb and viscous friction x (1 + u)  (low >= -1)
    tau_ext_amp_rel_<j>   joint j's external torque tau_d (both terms) x (1 + u)  (low >= -1)
    tau_ext_phase_rad     added to the external torque's phase (one phase, as in the paper)
    ic_offset_rad_<j>     added to joint j's initial position

`perturbation_size` is the largest |u| over the relative draws (the `*_rel_*` names): how far
the sampled arm and its friction and external torque are from nominal, as one number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.robot import Link, SerialArm

# name -> (what it varies per, the lowest physical `low`, whether `low` itself is allowed, why)
DISTRIBUTIONS: dict[str, tuple[str, float, bool, str]] = {
    "mass_rel": ("link", -1.0, False, "a link's mass would be zero or negative"),
    "com_rel": ("link", -math.inf, False, ""),
    "inertia_rel": ("link-axis", -1.0, False,
                    "a second moment of mass would be zero or negative: the link's inertia "
                    "would violate the triangle inequality"),
    "payload_kg": ("one", 0.0, True, "a payload mass would be negative"),
    "friction_rel": ("joint", -1.0, True, "a friction coefficient would be negative"),
    "tau_ext_amp_rel": ("joint", -1.0, True, "the external torque would change its sign"),
    "tau_ext_phase_rad": ("one", -math.inf, False, ""),
    "ic_offset_rad": ("joint", -math.inf, False, ""),
}
AXES = ("x", "y", "z")


class PerturbationError(ValueError):
    """Bad distributions; `problems` lists one message per problem, each naming its key."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class Distributions:
    """Uniform ranges (low, high) by name; names not given are (0, 0): not perturbed."""

    ranges: tuple[tuple[str, float, float], ...]

    def range(self, name: str) -> tuple[float, float]:
        for n, lo, hi in self.ranges:
            if n == name:
                return lo, hi
        return 0.0, 0.0


def distribution_problems(spec, where: str = "distributions") -> list[str]:
    """Every problem of a distributions mapping, one message each naming `where.<name>`."""
    if not isinstance(spec, dict):
        return [f"{where}: must be a mapping of parameter name to [low, high]"]
    out = []
    for name, value in spec.items():
        key = f"{where}.{name}"
        if name not in DISTRIBUTIONS:
            out.append(f"{key}: unknown parameter (known: {', '.join(DISTRIBUTIONS)})")
            continue
        if (not isinstance(value, list | tuple) or len(value) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) for v in value)):
            out.append(f"{key}: must be a range [low, high] of two finite numbers, got {value!r}")
            continue
        lo, hi = float(value[0]), float(value[1])
        _, floor, floor_ok, why = DISTRIBUTIONS[name]
        if lo > hi:
            out.append(f"{key}: inverted range [{lo:g}, {hi:g}] (low > high)")
        elif lo < floor or (lo == floor and not floor_ok):
            need = f"low {'>=' if floor_ok else '>'} {floor:g}"
            out.append(f"{key}: low {lo:g} is not physical: {why} (need {need})")
    return out


def parse_distributions(spec, where: str = "distributions") -> Distributions:
    problems = distribution_problems(spec, where)
    if problems:
        raise PerturbationError(problems)
    return Distributions(tuple((n, float(spec[n][0]), float(spec[n][1]))
                               for n in DISTRIBUTIONS if n in spec))


def draw_names(n_links: int) -> list[str]:
    """The names of one sample's draws, in the order they are drawn."""
    names = []
    for name, (per, *_rest) in DISTRIBUTIONS.items():
        if per == "one":
            names.append(name)
        elif per == "link-axis":
            names += [f"{name}_{k + 1}_{a}" for k in range(n_links) for a in AXES]
        else:
            names += [f"{name}_{k + 1}" for k in range(n_links)]
    return names


def _base(draw_name: str) -> str:
    return next(n for n in DISTRIBUTIONS if draw_name == n or draw_name.startswith(n + "_"))


@dataclass(frozen=True)
class RobotSample:
    robot: SerialArm                       # masses, CoMs, inertias perturbed
    payload_kg: float                      # at the tool point (plant.urdf.write_urdf)
    friction_factors: tuple[float, ...]    # per joint, on Coulomb and viscous friction
    tau_ext_factors: tuple[float, ...]     # per joint, on tau_d
    tau_ext_phase_offset_rad: float
    ic_offset_rad: tuple[float, ...]
    drawn: dict[str, float]
    perturbation_size: float


def rng_for(seed: int, i: int) -> np.random.Generator:
    """Sample i's generator: PCG64 on SeedSequence([seed, i]) (both integers >= 0)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(i)])))


def perturbed_link(link: Link, mass_u: float, com_u: float, sigma_u) -> Link:
    """`link` with mass x (1 + mass_u), CoM x (1 + com_u) and its second moments of mass
    x (1 + sigma_u[a]); a zero change leaves a value exactly as it was."""
    ixx, iyy, izz = link.inertia_kgm2
    sigma = (0.5 * (iyy + izz - ixx), 0.5 * (ixx + izz - iyy), 0.5 * (ixx + iyy - izz))
    d = [s * u for s, u in zip(sigma, sigma_u, strict=True)]
    inertia = (ixx + (d[1] + d[2]), iyy + (d[0] + d[2]), izz + (d[0] + d[1]))
    return Link(link.name, link.mass_kg * (1.0 + mass_u),
                tuple(c * (1.0 + com_u) for c in link.com_m), inertia)


def sample_robot(robot: SerialArm, dists: Distributions, seed: int, i: int) -> RobotSample:
    """Sample i of the study with `seed`: a pure function of its arguments."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(i, bool) or not isinstance(i, int) or i < 0:
        raise ValueError(f"sample index must be an integer >= 0, got {i!r}")
    n = robot.n_dof
    names = draw_names(n)
    unit = rng_for(seed, i).random(len(names))
    drawn = {}
    for name, u in zip(names, unit, strict=True):
        lo, hi = dists.range(_base(name))
        drawn[name] = float(lo + (hi - lo) * u)
    links = tuple(
        perturbed_link(lk, drawn[f"mass_rel_{k + 1}"], drawn[f"com_rel_{k + 1}"],
                       [drawn[f"inertia_rel_{k + 1}_{a}"] for a in AXES])
        for k, lk in enumerate(robot.links))
    arm = SerialArm(robot.name, robot.joints, links, robot.tool_offset_m, robot.base,
                    robot.gravity_mps2)
    per_joint = lambda base: tuple(drawn[f"{base}_{j + 1}"] for j in range(n))  # noqa: E731
    rel = [abs(v) for k, v in drawn.items() if "_rel_" in k]
    return RobotSample(
        robot=arm, payload_kg=drawn["payload_kg"],
        friction_factors=tuple(1.0 + u for u in per_joint("friction_rel")),
        tau_ext_factors=tuple(1.0 + u for u in per_joint("tau_ext_amp_rel")),
        tau_ext_phase_offset_rad=drawn["tau_ext_phase_rad"],
        ic_offset_rad=per_joint("ic_offset_rad"),
        drawn=drawn, perturbation_size=max(rel, default=0.0))
