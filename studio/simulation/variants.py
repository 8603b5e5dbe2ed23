"""Plant variants: the "truth" plant a controller meets, as factors on the nominal problem.

One model of model mismatch for robustness checks and studies alike: floor masses, story
stiffnesses and damper parameters scaled by factors, and optionally another damper model as the
truth (e.g. Spencer's Bouc-Wen in place of the modified Bingham model the controller was
designed on). Controllers are designed on the nominal problem; the variant is what they meet.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from studio.errors import StudioInputError
from studio.models.plant import CoupledPlant
from studio.models.structure import chain_stiffness, story_stiffnesses
from studio.problem import Problem
from studio.simulation.simulate import build_plant


@dataclass(frozen=True)
class PlantVariant:
    """Multiplicative factors of one uncertainty sample (1.0 = nominal).

    ``mass_factors`` per floor, ``stiffness_factors`` per story (or one factor for the whole
    stiffness matrix when it is not a shear-building chain), ``damper_factors`` as
    ``(parameter, factor)`` pairs (every damper alike); ``damper_model`` another damper model as
    the "truth" (its default parameters, then the factors), ``None`` for the problem's.
    """

    mass_factors: tuple[float, ...] = ()
    stiffness_factors: tuple[float, ...] = ()
    damper_factors: tuple[tuple[str, float], ...] = ()
    damper_model: str | None = None

    @property
    def nominal(self) -> bool:
        return self.damper_model is None and all(f == 1.0 for f in self.mass_factors + self.stiffness_factors) \
            and all(f == 1.0 for _, f in self.damper_factors)

    def columns(self) -> dict[str, float]:
        """Flat row columns: ``mass_f0``, ``stiffness_f0``, ``damper_f_a_f``, ..."""
        cols = {f"mass_f{i}": f for i, f in enumerate(self.mass_factors)}
        cols.update({f"stiffness_f{i}": f for i, f in enumerate(self.stiffness_factors)})
        cols.update({f"damper_{k}_f": f for k, f in self.damper_factors})
        if self.damper_model is not None:
            cols["damper_model"] = self.damper_model
        return cols


def apply_variant(problem: Problem, variant: PlantVariant) -> tuple[Problem, dict[str, float] | list[dict]]:
    """The perturbed problem (masses, stiffness) and the perturbed damper parameters (a dict for
    one damper, one dict per damper for several: the factors apply to every damper)."""
    p = problem
    if variant.mass_factors and any(f != 1.0 for f in variant.mass_factors):
        p = p.with_masses_scaled(variant.mass_factors)
    if variant.stiffness_factors and any(f != 1.0 for f in variant.stiffness_factors):
        K = p.structure.stiffness
        f = np.asarray(variant.stiffness_factors)
        if f.size == 1:
            K_new = K * f[0]
        else:
            k = story_stiffnesses(K)
            if k is None or k.size != f.size:
                raise StudioInputError("stiffness factors per story need a shear-building chain stiffness matrix")
            K_new = chain_stiffness(k * f)
        p = dataclasses.replace(p, structure=dataclasses.replace(p.structure, stiffness=K_new))
    factors = dict(variant.damper_factors)
    params = []
    for j, d in enumerate(problem.dampers):
        base = problem.damper_params(variant.damper_model or d.model, j)
        params.append({k: v * factors.get(k, 1.0) for k, v in base.items()})
    return p, params[0] if len(params) == 1 else params


def variant_plant(problem: Problem, variant: PlantVariant, damper: bool = True) -> CoupledPlant:
    """The "truth" plant of ``variant`` (``damper=False``: the structure without its damper)."""
    p, params = apply_variant(problem, variant)
    return build_plant(p, damper=damper, damper_model=variant.damper_model, damper_params=params if damper else None)


