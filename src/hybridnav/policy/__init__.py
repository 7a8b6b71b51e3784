"""The deployable policy: a numpy MLP actor (:class:`NumpyPolicy`) and the pretrained ones shipped with the package.

:mod:`hybridnav.learning` trains policies and writes them in this format; :mod:`hybridnav.navigation` runs them.
Neither JAX nor torch is needed to load or run one.
"""

from __future__ import annotations

from hybridnav.policy.numpy_policy import NumpyPolicy, PolicyError, from_sbx_params, from_sbx_ppo_params
from hybridnav.policy.shipped import (
    DEFAULT_POLICY_MAP,
    SHIPPED_POLICY_MAPS,
    SHIPPED_POLICY_METHODS,
    load_policy,
    resolve_policy,
    shipped_policy_path,
)

__all__ = [
    "DEFAULT_POLICY_MAP",
    "SHIPPED_POLICY_MAPS",
    "SHIPPED_POLICY_METHODS",
    "NumpyPolicy",
    "PolicyError",
    "from_sbx_params",
    "from_sbx_ppo_params",
    "load_policy",
    "resolve_policy",
    "shipped_policy_path",
]
