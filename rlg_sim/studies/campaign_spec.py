"""A campaign's spec: distributions over parameter-file keys, and the seeded samples drawn.

The spec is YAML, one entry per parameter-file key (dotted, inside its node section, as in
config/prototype.yaml and `rlg fit`), each value one of

    {uniform: [lo, hi]}
    {normal: [mean, sd]}            optionally with  clip: [lo, hi]
    {choice: [a, b, ...]}           optionally with  p: [pa, pb, ...]
    a plain value                   (fixed)

`clip` truncates the normal to [lo, hi] (the values are drawn from the normal restricted
there, by its inverse CDF: no probability piles up at the bounds). Every value a
distribution can take must lie in the key's range from the parameter table
(rlg_sim.params.param_table); a spec that breaks that, names a key the model does not read, or
gives a negative sd is refused before anything runs (:class:`SpecError`, one line naming the
key and what is allowed).

Sampling (:func:`unit_samples`, then :meth:`CampaignSpec.values`): each varying key takes
one coordinate u in [0, 1) of a point of the unit cube, turned into its value by the
distribution's inverse CDF. Sample i's point depends only on (method, seed, i) for
`random` (blocks of BLOCK points, block j drawn from numpy's PCG64 seeded with (seed, j))
and `sobol` (scrambled Sobol', scipy.stats.qmc), and on (seed, samples, i) for `lhs`
(a Latin hypercube is a design of all the samples at once): the same seed gives the same
landings however the work is split into chunks. ROS-free.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from rlg_sim.params.config import ConfigError, read_yaml
from rlg_sim.params.param_table import MODEL, ParamDef

#: Sampling methods: independent pseudo-random points, Latin hypercube, scrambled Sobol'.
METHODS = ("random", "lhs", "sobol")
#: Points per block of the `random` method (each block its own seeded generator).
BLOCK = 4096
#: The keys a spec may name: every key the model reads, by its dotted name.
SPEC_KEYS: dict[str, ParamDef] = {key: d for (_, key), d in MODEL.items()}


class SpecError(ValueError):
    """A campaign spec that cannot run; the message is one line naming the key."""


@dataclass(frozen=True)
class Distribution:
    """One key's distribution. kind: uniform, normal, choice or fixed.

    uniform: a = lo, b = hi; normal: a = mean, b = sd, clip = (lo, hi) or None; choice:
    values and p (probabilities, summing to 1); fixed: values = (value,).
    """

    key: str
    kind: str
    a: float = math.nan
    b: float = math.nan
    clip: tuple[float, float] | None = None
    values: tuple[Any, ...] = ()
    p: tuple[float, ...] = ()

    @property
    def varies(self) -> bool:
        return self.kind != "fixed"

    def from_unit(self, u: NDArray) -> NDArray:
        """Values for unit coordinates u in [0, 1), (n,): the inverse CDF."""
        if self.kind == "uniform":
            return self.a + u * (self.b - self.a)
        if self.kind == "normal":
            lo, hi = self.clip if self.clip is not None else (-math.inf, math.inf)
            c_lo, c_hi = ndtr((lo - self.a) / self.b), ndtr((hi - self.a) / self.b)
            # Keep strictly inside (0, 1): ndtri(0) is -inf.
            q = np.clip(c_lo + u * (c_hi - c_lo), 1e-300, 1.0 - 1e-16)
            return np.clip(self.a + self.b * ndtri(q), lo, hi)
        if self.kind == "choice":
            k = np.searchsorted(np.cumsum(self.p), u, side="right")
            return np.asarray(self.values)[np.minimum(k, len(self.values) - 1)]
        return np.full(len(u), self.values[0])

    def describe(self) -> str:
        if self.kind == "uniform":
            return f"uniform [{self.a:g}, {self.b:g}]"
        if self.kind == "normal":
            clip = f" clipped to [{self.clip[0]:g}, {self.clip[1]:g}]" if self.clip else ""
            return f"normal mean {self.a:g} sd {self.b:g}{clip}"
        if self.kind == "choice":
            return "choice " + ", ".join(f"{v} (p {q:.3g})"
                                         for v, q in zip(self.values, self.p, strict=True))
        return f"fixed {self.values[0]}"

    def to_yaml(self) -> Any:
        """The spec entry this distribution was parsed from (normalised)."""
        if self.kind == "uniform":
            return {"uniform": [self.a, self.b]}
        if self.kind == "normal":
            out: dict[str, Any] = {"normal": [self.a, self.b]}
            if self.clip:
                out["clip"] = list(self.clip)
            return out
        if self.kind == "choice":
            return {"choice": list(self.values), "p": list(self.p)}
        return self.values[0]


@dataclass(frozen=True)
class CampaignSpec:
    """The parsed spec: one Distribution per key, in the file's order."""

    distributions: tuple[Distribution, ...]

    @property
    def varying(self) -> tuple[Distribution, ...]:
        """The keys that vary, in order: each takes one coordinate of the unit cube."""
        return tuple(d for d in self.distributions if d.varies)

    @property
    def fixed(self) -> dict[str, Any]:
        """{key: value} of the fixed entries (applied to the parameter file as overrides)."""
        return {d.key: d.values[0] for d in self.distributions if not d.varies}

    @property
    def dimensions(self) -> int:
        return len(self.varying)

    def values(self, u: NDArray) -> dict[str, NDArray]:
        """{key: values (n,)} of the varying keys for unit points u, (n, dimensions)."""
        return {d.key: d.from_unit(u[:, j]) for j, d in enumerate(self.varying)}

    def to_yaml(self) -> str:
        return yaml.safe_dump({d.key: d.to_yaml() for d in self.distributions},
                              sort_keys=False)


def _number(key: str, what: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise SpecError(f"{key}: {what} {x!r}: expected a finite number")
    return float(x)


def _pair(key: str, what: str, x: Any) -> tuple[float, float]:
    if not isinstance(x, list | tuple) or len(x) != 2:
        raise SpecError(f"{key}: {what}: expected two numbers [a, b], got {x!r}")
    return _number(key, what, x[0]), _number(key, what, x[1])


def _in_range(d: ParamDef, key: str, x: Any, what: str) -> Any:
    why = d.error(x)
    if why is not None:
        raise SpecError(f"{key}: {what} {x!r} is outside the key's range: expected "
                        f"{d.allowed()}")
    return d.check(x)


def parse_entry(key: str, entry: Any) -> Distribution:
    """One spec entry -> Distribution; SpecError naming the key and the allowed range."""
    if key not in SPEC_KEYS:
        close = [k for k in SPEC_KEYS if k.split(".")[-1] == key.split(".")[-1]]
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise SpecError(f"{key!r}: not a key of the model's parameter table{hint}; a spec "
                        "names the model's parameter-file keys (sections /** and sim_plant, "
                        "e.g. ground.mu_static, terrain.slope_rad); a campaign lands on the "
                        "true roll, so the IMU's and the nodes' own keys change nothing")
    d = SPEC_KEYS[key]
    numeric = d.kind in ("float",)
    if not isinstance(entry, Mapping):
        return Distribution(key, "fixed", values=(_in_range(d, key, entry, "value"),))
    kinds = [k for k in ("uniform", "normal", "choice") if k in entry]
    extra = set(entry) - {"uniform", "normal", "choice", "clip", "p"}
    if len(kinds) != 1 or extra:
        raise SpecError(f"{key}: expected one of {{uniform: [lo, hi]}}, {{normal: [mean, sd]}} "
                        f"(clip: [lo, hi] optional), {{choice: [...]}} (p: [...] optional) or "
                        f"a plain value, got {dict(entry)!r}")
    kind = kinds[0]
    if kind in ("uniform", "normal") and not numeric:
        raise SpecError(f"{key}: a {d.kind} key takes {{choice: [...]}} or a plain value, not "
                        f"{kind} (expected {d.allowed()})")
    if "clip" in entry and kind != "normal":
        raise SpecError(f"{key}: clip goes with normal only")
    if "p" in entry and kind != "choice":
        raise SpecError(f"{key}: p goes with choice only")
    if kind == "uniform":
        lo, hi = _pair(key, "uniform", entry["uniform"])
        if not lo < hi:
            raise SpecError(f"{key}: uniform [{lo:g}, {hi:g}]: expected lo < hi (a plain value "
                            "fixes a key)")
        _in_range(d, key, lo, "uniform bound")
        _in_range(d, key, hi, "uniform bound")
        return Distribution(key, "uniform", lo, hi)
    if kind == "normal":
        mean, sd = _pair(key, "normal", entry["normal"])
        if sd < 0:
            raise SpecError(f"{key}: normal sd {sd:g}: expected sd > 0")
        if sd == 0:
            raise SpecError(f"{key}: normal sd 0: a plain value fixes a key")
        clip = None
        if "clip" in entry:
            clip = _pair(key, "clip", entry["clip"])
            if not clip[0] < clip[1]:
                raise SpecError(f"{key}: clip [{clip[0]:g}, {clip[1]:g}]: expected lo < hi")
            _in_range(d, key, clip[0], "clip bound")
            _in_range(d, key, clip[1], "clip bound")
            mass = ndtr((clip[1] - mean) / sd) - ndtr((clip[0] - mean) / sd)
            if not mass > 1e-9:
                raise SpecError(f"{key}: clip [{clip[0]:g}, {clip[1]:g}] leaves no probability "
                                f"of normal mean {mean:g} sd {sd:g}")
        elif d.lo > -math.inf or d.hi < math.inf:
            raise SpecError(f"{key}: a normal reaches outside the key's range ({d.allowed()}): "
                            f"add clip: [lo, hi] inside it")
        return Distribution(key, "normal", mean, sd, clip=clip)
    values = entry["choice"]
    if not isinstance(values, list | tuple) or not values:
        raise SpecError(f"{key}: choice: expected a non-empty list of values")
    checked = tuple(_in_range(d, key, v, "choice") for v in values)
    if "p" in entry:
        p = entry["p"]
        if not isinstance(p, list | tuple) or len(p) != len(values):
            raise SpecError(f"{key}: p: expected {len(values)} probabilities, one per choice")
        probs = [_number(key, "p", x) for x in p]
        if any(x < 0 for x in probs) or not math.isclose(sum(probs), 1.0, abs_tol=1e-6):
            raise SpecError(f"{key}: p {probs}: expected probabilities >= 0 summing to 1")
    else:
        probs = [1.0 / len(values)] * len(values)
    return Distribution(key, "choice", values=checked, p=tuple(probs))


def parse_spec(doc: Any, source: str = "spec") -> CampaignSpec:
    """A CampaignSpec from the YAML document (a mapping of key to entry)."""
    if not isinstance(doc, Mapping) or not doc:
        raise SpecError(f"{source}: expected a mapping of parameter-file keys to distributions")
    dists = tuple(parse_entry(str(k), v) for k, v in doc.items())
    if not any(d.varies for d in dists):
        raise SpecError(f"{source}: nothing varies (every entry is a plain value)")
    return CampaignSpec(dists)


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and parse a spec file; SpecError names the file and the problem."""
    path = Path(path)
    try:
        doc = read_yaml(path, "campaign spec")
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    try:
        return parse_spec(doc, str(path))
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


def unit_samples(method: str, seed: int, dimensions: int, samples: int, start: int,
                 stop: int) -> NDArray:
    """Points start..stop-1 of the campaign's design in the unit cube, (stop - start, d).

    samples: the campaign's total (used by lhs only, whose design spans all of them).
    """
    if method not in METHODS:
        raise ValueError(f"sampling method {method!r}: expected one of {', '.join(METHODS)}")
    if not 0 <= start <= stop <= samples:
        raise ValueError(f"samples {start}..{stop}: expected inside 0..{samples}")
    d, n = int(dimensions), stop - start
    if method == "random":
        blocks = []
        for j in range(start // BLOCK, (stop - 1) // BLOCK + 1 if n else start // BLOCK):
            rng = np.random.default_rng([int(seed), j])
            blocks.append(rng.random((BLOCK, d)))
        if not blocks:
            return np.empty((0, d))
        allpts = np.concatenate(blocks)
        first = start - (start // BLOCK) * BLOCK
        return allpts[first:first + n]
    from scipy.stats import qmc

    if method == "sobol":
        engine = qmc.Sobol(d, scramble=True, seed=int(seed))
        if start:  # (fast_forward(0) is refused)
            engine.fast_forward(start)
        with warnings.catch_warnings():  # balance needs 2^m points; a chunk is a stretch
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(n)
    return qmc.LatinHypercube(d, seed=int(seed)).random(samples)[start:stop]
