"""Configuration: one dataclass per stage, grouped in :class:`MatchConfig`.

Every stage's defaults work on unit-area meshes and in TOSCA units alike: the pipeline
normalises the full shape and its parts together (area(full) = 1) before any stage runs.
Configs round-trip through plain dicts, JSON and TOML (``report.json`` records them).
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from .dataterm import DataTermConfig
from .errors import InputError
from .hamiltonian import HamiltonianConfig
from .rpmr import RPMRConfig
from .segmentation import SegmentationConfig
from .zoomout import ZoomOutConfig


@dataclass
class DescriptorConfig:
    """Descriptor choice.

    Attributes
    ----------
    kind : {"shot", "wks"}
        SHOT (352-d for 10 bins) or the Wave Kernel Signature.
    shot_radius : float
        SHOT radius as a fraction of sqrt(area(full)); the same absolute radius on all shapes.
    shot_bins : int
    shot_variant : {"official", "pfm"}
    wks_energies : int
    """

    kind: Literal["shot", "wks"] = "shot"
    shot_radius: float = 0.05
    shot_bins: int = 10
    shot_variant: Literal["official", "pfm"] = "official"
    wks_energies: int = 100


@dataclass
class SolverConfig:
    """Algorithm 1 (alternating Q-step and joint z-step).

    Attributes
    ----------
    k : int
        Number of Laplacian eigenpairs of every shape.
    gamma1 : float
        Weight of the Hamiltonian part regulariser R_part (0 disables it: "no R_part").
    joint : bool
        Solve all parts jointly (partition of unity couples them). False = every part on its own
        (FSPM per part with its own localisation, the paper's baseline).
    max_outer : int
        Outer iterations of Algorithm 1.
    z_maxiter : int
        L-BFGS iterations per z-step.
    tol : float
        Stop when the total energy decreases by less than this (relative).
    init : {"transport", "ones"}
        Initial indicators: the part's indicator transported by the first Q-step's map
        ("transport"), or η = 1 everywhere ("ones").
    seed : int
    """

    k: int = 90
    gamma1: float = 1.0
    joint: bool = True
    max_outer: int = 4
    z_maxiter: int = 60
    tol: float = 1e-3
    init: Literal["transport", "ones"] = "transport"
    seed: int = 0
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)
    data: DataTermConfig = field(default_factory=DataTermConfig)
    hamiltonian: HamiltonianConfig = field(default_factory=HamiltonianConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)


@dataclass
class RefineConfig:
    """Point-map refinement (paper §4.2).

    Attributes
    ----------
    method : {"regzoomout", "zoomout", "icp", "none"}
        Regularized ZoomOut (k-NN alternating with RPMR), plain ZoomOut (k-NN only), ICP
        (orthogonal Procrustes in the solver's bases) or the solver's map unchanged.
    non_colliding : bool
        Restrict each part's targets to its localised region {η_i > 0.5} grown by
        ``grow_rings`` rings.
    grow_rings : int
    icp_iters : int
    """

    method: Literal["regzoomout", "zoomout", "icp", "none"] = "regzoomout"
    non_colliding: bool = True
    grow_rings: int = 3
    icp_iters: int = 20
    zoomout: ZoomOutConfig = field(default_factory=ZoomOutConfig)


@dataclass
class MatchConfig:
    """Everything :func:`spfc_core.pipeline.match` needs."""

    solver: SolverConfig = field(default_factory=SolverConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<config>") -> MatchConfig:
        return _from_dict(cls, data, source)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_file(cls, path: str | Path) -> MatchConfig:
        """Read a TOML or JSON file; unknown keys and wrong types raise :class:`InputError`."""
        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise InputError(p, f"cannot read config ({exc})") from None
        try:
            data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
        except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
            raise InputError(p, f"invalid {p.suffix.lstrip('.').upper() or 'TOML'}: {exc}") from None
        return cls.from_dict(data, str(p))


_NESTED = {
    "solver": SolverConfig,
    "refine": RefineConfig,
    "descriptors": DescriptorConfig,
    "data": DataTermConfig,
    "hamiltonian": HamiltonianConfig,
    "segmentation": SegmentationConfig,
    "zoomout": ZoomOutConfig,
    "rpmr": RPMRConfig,
}


def _from_dict(cls: type, data: dict[str, Any], source: str, prefix: str = "") -> Any:
    if not isinstance(data, dict):
        raise InputError(source, f"{prefix or 'config'} must be a table, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in names:
            raise InputError(source, f"unknown config key {where!r}; expected one of "
                             + ", ".join(sorted(names)))
        if key in _NESTED and dataclasses.is_dataclass(_NESTED[key]):
            kwargs[key] = _from_dict(_NESTED[key], value, source, where + ".")
        else:
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(source, f"invalid {prefix.rstrip('.') or 'config'}: {exc}") from None
