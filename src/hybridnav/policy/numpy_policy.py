"""The deployable policy: the SAC actor's weights run with numpy alone (no JAX, no torch at run time).

The actor is an MLP (ReLU hidden layers; tanh for a PPO actor, ``meta["activation"]``) whose mean head gives the
deterministic action ``tanh(mean)`` (``clip(mean)`` for a PPO actor, ``meta["output"] == "clip"``) in [-1, 1]^2
(Eq. 1's normalized (v, w)). At deployment the paper multiplies the tanh input by a slope factor in
(0, 1] to damp oscillation (section 4.3.2, Fig. 22): ``tanh(slope * mean)``.

File format: ``.npz`` with ``W0, b0, W1, b1, ...`` (the mean head last) and ``meta`` (JSON: obs_dim, beams, map,
method, seed, steps, command, created).
"""

from __future__ import annotations

import json
import pathlib
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybridnav.errors import HybridnavError
from hybridnav.io import atomic_savez


class PolicyError(HybridnavError, ValueError):
    """A policy file is missing, corrupt, or does not fit the observation it is given."""


@dataclass
class NumpyPolicy:
    """An MLP actor: ``weights`` [(W (in, out), b (out,)), ...], ReLU between layers, tanh on the output."""

    weights: list[tuple[np.ndarray, np.ndarray]]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0][0].shape[0])

    @property
    def memory(self) -> bool:
        """Whether the policy reads the memory observation (:mod:`hybridnav.policy.memory`) after [Target, scan]."""
        return self.meta.get("observation") == "memory"

    @property
    def beams(self) -> int:
        """The LiDAR ranges in its observation."""
        from hybridnav.policy.memory import MEMORY_FEATURES

        if self.memory:  # [Target, k ranges, k previous ranges, 5 features]
            return (self.obs_dim - 1 - MEMORY_FEATURES) // 2
        return self.obs_dim - 1

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """The pre-tanh mean (..., 2) for observations (..., obs_dim)."""
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1] != self.obs_dim:
            what = f"Target + {self.beams} ranges" + (" + memory" if self.memory else "")
            raise PolicyError(
                f"the policy expects {self.obs_dim} observation entries ({what}), got {x.shape[-1]}; "
                "use an env with the policy's beam count"
                + (" and observation.memory" if self.memory else "")
                + " or resample the scan"
            )
        if not np.all(np.isfinite(x)):
            raise PolicyError("observation has NaN/inf entries; normalize ranges (no return = 1.0) first")
        tanh_hidden = self.meta.get("activation", "relu") == "tanh"
        for k, (w, b) in enumerate(self.weights):
            x = x @ w + b
            if k < len(self.weights) - 1:
                x = np.tanh(x) if tanh_hidden else np.maximum(x, 0.0)
        return x

    def act(self, obs: np.ndarray, slope: float = 1.0) -> np.ndarray:
        """Deterministic normalized action(s) in [-1, 1]: ``tanh(slope * mean)``, slope in (0, 1]."""
        if not 0.0 < slope <= 1.0:
            raise PolicyError(f"tanh slope must be in (0, 1], got {slope}")
        if self.meta.get("output", "tanh") == "clip":  # a Gaussian policy without squashing (PPO): clip(mean)
            out: np.ndarray = np.clip(slope * self.mean(obs), -1.0, 1.0)
        else:
            out = np.tanh(slope * self.mean(obs))
        return out.astype(np.float32)

    # ------------------------------------------------------------------------------------------ files

    def save(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write atomically (temp file + rename), so an interrupted save never leaves a broken policy."""
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {}
        for k, (w, b) in enumerate(self.weights):
            arrays[f"W{k}"] = np.asarray(w, dtype=np.float32)
            arrays[f"b{k}"] = np.asarray(b, dtype=np.float32)
        meta = {"created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **self.meta}
        arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        atomic_savez(path, **arrays)
        return path

    @staticmethod
    def load(path: str | pathlib.Path) -> NumpyPolicy:
        from hybridnav.io import read_npz

        path = pathlib.Path(path)
        z = read_npz(path, "policy file", PolicyError)
        n = sum(1 for k in z if k.startswith("W"))
        try:
            weights = [(np.asarray(z[f"W{k}"], np.float64), np.asarray(z[f"b{k}"], np.float64)) for k in range(n)]
            meta = json.loads(bytes(z["meta"]).decode()) if "meta" in z else {}
        except (KeyError, TypeError, ValueError) as e:  # a missing layer, text arrays, meta that is not JSON
            raise PolicyError(f"{path}: not a hybridnav policy file ({e})") from e
        if not isinstance(meta, dict):
            raise PolicyError(f"{path}: not a hybridnav policy file (its meta is not a JSON object)")
        if not weights:
            raise PolicyError(f"{path}: no layers in the policy file")
        for k, (w, b) in enumerate(weights):
            if w.ndim != 2 or b.shape != (w.shape[1],) or w.size == 0:
                raise PolicyError(f"{path}: layer {k} has weights {w.shape} and biases {b.shape}, which do not fit")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise PolicyError(
                    f"{path}: layer {k} has NaN/inf weights (a diverged training?); train again or use another policy"
                )
        for k in range(1, len(weights)):
            if weights[k][0].shape[0] != weights[k - 1][0].shape[1]:
                raise PolicyError(f"{path}: layer {k} does not fit layer {k - 1}")
        if weights[-1][0].shape[1] != 2:
            raise PolicyError(f"{path}: the output layer must have 2 units (v, w)")
        return NumpyPolicy(weights, meta)


def from_sbx_params(params: Any, meta: dict[str, Any] | None = None) -> NumpyPolicy:
    """The deterministic actor of an SBX ``SquashedGaussianActor``: its Dense layers but the last (log std)."""
    p = params.get("params", params)
    names = sorted((k for k in p if k.startswith("Dense_")), key=lambda k: int(k.split("_")[1]))
    layers = [(np.asarray(p[k]["kernel"], dtype=np.float64), np.asarray(p[k]["bias"], dtype=np.float64)) for k in names]
    return NumpyPolicy(layers[:-1], dict(meta or {}))


def from_sbx_ppo_params(params: Any, meta: dict[str, Any] | None = None) -> NumpyPolicy:
    """The deterministic actor of an SBX PPO ``Actor``: tanh hidden layers, the mean head last, ``clip(mean)``."""
    p = params.get("params", params)
    names = sorted((k for k in p if k.startswith("Dense_")), key=lambda k: int(k.split("_")[1]))
    layers = [(np.asarray(p[k]["kernel"], dtype=np.float64), np.asarray(p[k]["bias"], dtype=np.float64)) for k in names]
    return NumpyPolicy(layers, {**(meta or {}), "activation": "tanh", "output": "clip"})
