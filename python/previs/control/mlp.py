"""A small neural-net controller (the paper's example of a software component) and a search
that improves it over previs runs.

:class:`MLP` is a multilayer perceptron in numpy (tanh hidden layers, tanh outputs), its weights
kept in a JSON file; :meth:`MLP.torch` gives the same net as a ``torch.nn.Sequential`` where
PyTorch is installed (optional). :class:`MLPSteering` lets one steer the wheeled robot of
:mod:`previs.control.robots`. :func:`random_search` is an elitist (1 + lambda) evolution strategy
with the 1/5 success rule for its step: each candidate is scored by a full previs run.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelError
from .robots import GoalSeeking

__all__ = ["MLP", "MLPSteering", "mlp_steering", "random_search"]


class MLP:
    """``sizes = (inputs, hidden..., outputs)``; ``layers``: list of ``(W (out, in), b (out,))``."""

    def __init__(self, sizes: Sequence[int], layers: list | None = None, seed: int | None = None,
                 scale: float = 0.0) -> None:  # fmt: skip
        self.sizes = tuple(int(s) for s in sizes)
        if len(self.sizes) < 2:
            raise ModelError("an MLP needs at least an input and an output size")
        if layers is None:
            rng = np.random.default_rng(seed)
            layers = [(rng.normal(0, scale, (o, i)), np.zeros(o)) for i, o in zip(self.sizes, self.sizes[1:])]
        self.layers = [(np.asarray(w, float), np.asarray(b, float)) for w, b in layers]
        for (w, b), i, o in zip(self.layers, self.sizes, self.sizes[1:]):
            if w.shape != (o, i) or b.shape != (o,):
                raise ModelError(f"layer weights must be ({o}, {i}) and ({o},), got {w.shape} and {b.shape}")

    def __call__(self, x: Any) -> np.ndarray:
        """Outputs in (-1, 1) for inputs ``x`` (inputs,) or (batch, inputs)."""
        h = np.asarray(x, float)
        for w, b in self.layers:
            h = np.tanh(h @ w.T + b)
        return h

    @property
    def n_params(self) -> int:
        return sum(w.size + b.size for w, b in self.layers)

    def params(self) -> np.ndarray:
        """All weights as one flat (P,) vector."""
        return np.concatenate([np.concatenate([w.ravel(), b]) for w, b in self.layers])

    def with_params(self, p: Any) -> MLP:
        """A copy with weights from a flat vector (the inverse of :meth:`params`)."""
        p = np.asarray(p, float)
        if p.shape != (self.n_params,):
            raise ModelError(f"an MLP of sizes {self.sizes} has {self.n_params} weights, got {p.shape}")
        out, k = [], 0
        for i, o in zip(self.sizes, self.sizes[1:]):
            out.append((p[k : k + o * i].reshape(o, i), p[k + o * i : k + o * i + o]))
            k += o * i + o
        return MLP(self.sizes, out)

    def save(self, path: str | Path) -> None:
        doc = {"sizes": self.sizes, "activation": "tanh",
               "layers": [{"W": w.tolist(), "b": b.tolist()} for w, b in self.layers]}  # fmt: skip
        Path(path).write_text(json.dumps(doc, indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> MLP:
        try:
            doc = json.loads(Path(path).read_text())
            return cls(doc["sizes"], [(x["W"], x["b"]) for x in doc["layers"]])
        except (OSError, KeyError, TypeError, ValueError) as e:
            raise ModelError(f"cannot read MLP weights from {path}: {e}") from None

    def torch(self):
        """The same net as a ``torch.nn.Sequential`` of Linear and Tanh layers (float64).

        Needs PyTorch (optional: ``pip install torch``)."""
        try:
            import torch
        except ImportError:
            raise ModelError("MLP.torch needs PyTorch, which is not installed") from None
        mods = []
        for w, b in self.layers:
            lin = torch.nn.Linear(w.shape[1], w.shape[0]).double()
            with torch.no_grad():
                lin.weight.copy_(torch.from_numpy(w))
                lin.bias.copy_(torch.from_numpy(b))
            mods += [lin, torch.nn.Tanh()]
        return torch.nn.Sequential(*mods)


def _as_numpy_net(net: Any) -> Callable[[np.ndarray], np.ndarray]:
    if isinstance(net, MLP):
        return net
    import torch  # a torch module: evaluate it without gradients

    def run(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(np.asarray(x, np.float64))).numpy()

    return run


class MLPSteering(GoalSeeking):
    """The wheeled robot steered to ``goal`` by a net: inputs ``(sin e, cos e, min(dist / 20, 1),
    100 x yaw rate)`` (e: heading error, radians; yaw rate in radians per round), outputs
    ``(drive, turn)`` in (-1, 1) mapped to wheel spins ``speed * (1 + drive -+ turn)`` (left, right);
    stops within ``reach``. ``net``: an :class:`MLP`
    of sizes (4, ..., 2), or the same net in PyTorch (``MLP.torch()``).
    """

    inputs, outputs = 4, 2

    def __init__(self, net: Any, goal: Any, speed: float = 0.15, reach: float = 5.0, **kw: Any) -> None:
        super().__init__(goal, speed, reach, **kw)
        self.net = _as_numpy_net(net)

    def steer(self, e: float, dist: float, rate: float) -> tuple[float, float]:
        out = np.asarray(self.net(np.array([np.sin(e), np.cos(e), min(dist / 20, 1.0), 100 * rate])))
        return (self.speed * (1 + out[0] - out[1]), self.speed * (1 + out[0] + out[1]))


def random_search(score: Callable[[np.ndarray], float] | None, x0: Any, *, sigma: float = 0.3,
                  iterations: int = 20, population: int = 4, seed: int = 0,
                  log: Callable[[int, float, float], Any] | None = None,
                  scores: Callable[[list[np.ndarray]], list[float]] | None = None):  # fmt: skip
    """Maximise ``score(x)`` from ``x0`` by an elitist (1 + lambda) evolution strategy.

    Each iteration scores ``population`` Gaussian perturbations of the best point (step
    ``sigma``) and keeps the best if it beats the incumbent; ``sigma`` grows by 1.5 on a success and
    shrinks by 1.5^(-1/4) otherwise (the 1/5 rule). Returns ``(best_x, history)``: ``history`` the
    best score after each iteration (index 0: the start), never decreasing.

    ``scores(points) -> list of scores``, if given, scores a whole batch at once (the start alone,
    then each iteration's candidates) in place of ``score``: a sweep backend's workers run an
    iteration's candidates in parallel (``examples/train_mlp.py``), and the search is the same,
    bit for bit, since each score is.
    """
    if scores is None:
        if score is None:
            raise ModelError("random_search needs score or scores")
        scores = lambda xs: [score(x) for x in xs]  # noqa: E731
    rng = np.random.default_rng(seed)
    best = np.asarray(x0, float).copy()
    best_score = float(scores([best])[0])
    history = [best_score]
    for it in range(iterations):
        cands = best + sigma * rng.standard_normal((population, len(best)))
        batch = [float(s) for s in scores(list(cands))]
        k = int(np.argmax(batch))
        if batch[k] > best_score:
            best, best_score = cands[k], batch[k]
            sigma *= 1.5
        else:
            sigma *= 1.5**-0.25
        history.append(best_score)
        if log is not None:
            log(it + 1, best_score, sigma)
    return best, history


def mlp_steering(weights: str, goal: Any, **kw: Any) -> MLPSteering:
    """An :class:`MLPSteering` with its net read from a weights file (JSON, :meth:`MLP.save`);
    for scene files: ``object = "previs.control.mlp:mlp_steering"``, ``params = { weights = ...,
    goal = [x, y] }`` (a relative path is taken from the current directory)."""
    return MLPSteering(MLP.load(weights), goal, **kw)
