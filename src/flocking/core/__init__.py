"""Pure math of the flocking laws: sigma-norm, bump and action functions, neighbour pairs."""

from flocking.core.neighborhood import Neighborhood, scatter_add, scatter_antisymmetric
from flocking.core.potentials import (
    bump,
    phi,
    phi_alpha,
    phi_beta,
    sigma_1,
    sigma_1_vec,
    sigma_grad,
    sigma_norm,
    sigma_norm_of_length,
)

__all__ = [
    "Neighborhood",
    "bump",
    "phi",
    "phi_alpha",
    "phi_beta",
    "scatter_add",
    "scatter_antisymmetric",
    "sigma_1",
    "sigma_1_vec",
    "sigma_grad",
    "sigma_norm",
    "sigma_norm_of_length",
]
