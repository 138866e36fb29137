"""Configuration: one dataclass per stage, grouped in :class:`MatchConfig`.

Every stage's defaults work on unit-area meshes and in TOSCA units alike: the pipeline
normalises the full shape and its parts together (area(full) = 1) before any stage runs.
Configs round-trip through plain dicts, JSON and TOML (``report.json`` records them).
"""

from __future__ import annotations

import dataclasses
import json
import numbers
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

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
        Default 1 (the paper's full objective). R_part acts twice: it chooses among region
        proposals by the exact spectrum of each proposed region (``proposal_select``), and it
        is the band-limited term of the z-step (:attr:`HamiltonianConfig.resolve_band`). On
        shrec16-multipart (m = 3, cuts, 16 problems) mean IoU 0.861 with it against 0.856 with
        γ1 = 0 (better on 9 problems, worse on 2; holes 0.715 / 0.708, not consistent), at
        about 1.8x the time (15.8 s against 9.0 s per 3-part 10k problem end to end). The z-step
        term alone is neutral (0.854): from the binary re-localised start the z-step changes
        no label (0 in 15 of 16 problems, ``energy_history[i]["z_label_changes"]``), and at
        |z| = 1.5 the paper's potential is dominated by its inside offset
        (:attr:`HamiltonianConfig.sharpness`). Aligning all k_h = 20 eigenvalues in the
        K = 200 basis had lowered the IoU (0.827 → 0.793), because small parts' eigenvalues
        lie outside what the basis resolves (BENCHMARKS.md). Set 0 for speed.
    joint : bool
        Solve all parts jointly (partition of unity couples them). False = every part on its own
        (FSPM per part with its own localisation, the paper's baseline).
    max_outer : int
        Outer iterations of Algorithm 1.
    z_maxiter : int
        L-BFGS iterations per z-step.
    tol : float
        Stop when the total energy decreases by less than this (relative).
    init : {"proposal", "transport", "ones"}
        Initial indicators (never ground truth). ``"proposal"`` (default): descriptor-vote
        region proposals (:mod:`spfc_core.proposals`: each part vertex votes for its
        ``proposal_knn`` nearest full-shape descriptors, vote density heat-smoothed with
        ``t = proposal_heat_t · area(part)``, competitive area-capped assignment with a null
        label). ``"transport"``: η = 1, first Q-step, the part's constant function carried by
        Φ_Y Q_i. ``"ones"``: η = 1 everywhere.
    seed : int
    proposal_knn : int
        Neighbours per part vertex in the descriptor vote.
    proposal_heat_t : float
        Heat-filter time of the vote density, in units of the part's area.
    proposal_select : bool
        Multi-start initialisation (only with R_part, ``gamma1 > 0``): proposals for every
        ``(knn, heat_t)`` in ``proposal_select_knn × proposal_select_heat_t``, and every part
        keeps the one whose region's Dirichlet spectrum (first ``proposal_select_k``
        eigenvalues) best matches its own, i.e. the smallest R_part of the binary region
        computed exactly (:func:`spfc_core.proposals.select_regions`). ``gamma1 = 0`` drops it
        with the rest of R_part. Measured on shrec16-multipart (16 problems, m = 3): initial
        IoU 0.796 → 0.830, final IoU 0.854 → 0.861, end-to-end error 3.60 → 3.04 ×100. On
        FAUST_r multi-part (complete, near-isometric pieces) it is worse end to end, 4.53 →
        5.87 ×100 and IoU 0.882 → 0.877, because two subjects end in flipped maps: set it
        False for such data.
    proposal_select_knn : tuple of int
    proposal_select_heat_t : tuple of float
    proposal_select_k : int
    proposal_select_min_parts : int
        The choice runs only for problems with at least this many parts (default 2). On the 16
        pairwise SHREC'16 cuts (m = 1) it made the end-to-end error worse, 1.39 → 2.10 ×100
        (michael shape_2 8.4 → 18.3, cat shape_1 2.1 → 4.0). A piece covering half the shape
        gives candidate regions that differ little, and the spectrum then picks the smoother
        one, from which the later steps do worse (BENCHMARKS.md).
    proposal_geodesic : bool
        Place every part as a whole before the descriptor votes
        (:mod:`spfc_core.localisation`): anchor matches that agree on geodesic distances,
        then a dense map from the geodesic proximity to the kept anchors; its image density
        replaces the part's vote density. Parts without a placement keep the votes.
        Development split (SHREC'16 cuts, m = 3, 20 problems): initial IoU 0.724 → 0.841
        (better on 18, worse on 2: michael shape_1 and shape_3, pieces of 391–771 vertices).
    proposal_geodesic_min_parts : int
        The placement runs only for problems with at least this many parts (default 2: the
        pairwise path is unchanged).
    proposal_geodesic_anchors : int
        Anchors per part.
    proposal_geodesic_candidates : int
        Candidate full-shape places per anchor.
    proposal_geodesic_tolerance : float
        Relative tolerance of the geodesic agreement of two anchor matches.
    proposal_geodesic_min_score : float
        Placements scoring below this (consistency in [0, 1]) are not used.
    proposal_geodesic_fallback : bool
        With the spectral choice (``proposal_select``), a placed part falls back to its votes
        where the vote region matches the part's Dirichlet spectrum
        ``proposal_geodesic_spectral_margin`` times better than the placement's region. Off by
        default: neutral on the development split (initial IoU 0.841 with and without, 20
        cuts problems; michael shape_1 / shape_3 +0.03 / +0.02, horse shape_3 −0.04), and it
        costs the 9-setting multi-start.
    proposal_geodesic_spectral_margin : float
        Chosen on the development split (cuts, 8 problems, 24 parts): with 1 (the better
        spectrum wins) 7 good placements were replaced by worse vote regions, since the
        spectrum prefers the smoother region (mismatch ratios votes / placement 0.52–0.98);
        the right replacements (michael) had ratios 0.18, 0.27 and 0.47.
    init_z : float
        |z| of the binary initial indicators (η = 0.95 / 0.05 for 1.5).
    q_maxiter_warm : int
        MADMM outer iterations of the warm-started Q-steps after the first (0 = as the first).
    final_q_step : bool
        Run the Q-step after the last z-step (the returned Q_i then fits the returned η_i).
    relocalise : bool
        Before every z-step, re-initialise Z from the image of the current point maps
        (heat-smoothed, same competitive assignment); PFM likewise restarts its v-step from
        the indicator transported by the current map.
    reloc_heat_t : float
        Heat-filter time of the map-image density, in units of the part's area.
    reloc_rings : int
        The map's targets are restricted to the current region grown by this many rings.
    reloc_blend : float
        Weight of the descriptor-vote density mixed into the map-image density (0 = map only).
    reloc_blend_placed : float
        The same weight for the parts with a geodesic placement (``proposal_geodesic``): their
        placement density, mixed into every re-localisation, keeps the loop near the placement.
        Chosen on the development split (cuts cat shape_5, shape_7, dog shape_3, m = 3): 0.5
        against 0 raised the final IoU 0.756 → 0.825, 0.799 → 0.841, 0.723 → 0.789, where the
        re-localisation from the point maps had lost IoU the placement had.
    reloc_zoomout : bool
        Upsample each map by a light partial ZoomOut (10 → r_i, subsampled) before taking its
        image for the re-localisation.
    reloc_zoomout_step : int
        ZoomOut growth step of that upsampling.
    reloc_z : float
        ``> 0``: soft z-step starts: after each re-localisation a vertex's own row starts at
        ``z = reloc_z`` and the other rows share the rest of the partition of unity (0 = the
        binary ``±init_z`` start, default). From the binary start the z-step changes no label
        (0 in 15 of 16 shrec16-multipart problems); from ``reloc_z = 0.3`` it changes 12–208
        per z-step with R_part, and the mean IoU is about the same (0.857 with R_part at
        sharpness 2, 0.852 without, against 0.854 / 0.856 binary; BENCHMARKS.md).
    """

    k: int = 90
    gamma1: float = 1.0
    joint: bool = True
    max_outer: int = 2
    z_maxiter: int = 20
    tol: float = 1e-3
    init: Literal["proposal", "transport", "ones"] = "proposal"
    seed: int = 0
    proposal_knn: int = 3
    proposal_heat_t: float = 0.01
    proposal_select: bool = True
    proposal_select_knn: tuple[int, ...] = (1, 3, 5)
    proposal_select_heat_t: tuple[float, ...] = (0.01, 0.03, 0.1)
    proposal_select_k: int = 8
    proposal_select_min_parts: int = 2
    proposal_geodesic: bool = True
    proposal_geodesic_min_parts: int = 2
    proposal_geodesic_anchors: int = 16
    proposal_geodesic_candidates: int = 5
    proposal_geodesic_tolerance: float = 0.15
    proposal_geodesic_min_score: float = 0.3
    proposal_geodesic_fallback: bool = False
    proposal_geodesic_spectral_margin: float = 3.0
    init_z: float = 1.5
    q_maxiter_warm: int = 30
    final_q_step: bool = True
    relocalise: bool = True
    reloc_heat_t: float = 0.01
    reloc_rings: int = 3
    reloc_blend: float = 0.0
    reloc_blend_placed: float = 0.5
    reloc_zoomout: bool = True
    reloc_zoomout_step: int = 2
    reloc_z: float = 0.0
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)
    data: DataTermConfig = field(default_factory=DataTermConfig)
    hamiltonian: HamiltonianConfig = field(default_factory=HamiltonianConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)

    def __post_init__(self) -> None:
        def bad(name: str, rule: str) -> InputError:
            return InputError(
                f"SolverConfig.{name}", f"must be {rule}, got {getattr(self, name)!r}"
            )

        for name, lo in (
            ("k", 1),
            ("max_outer", 0),
            ("z_maxiter", 1),
            ("proposal_knn", 1),
            ("proposal_select_k", 1),
            ("proposal_select_min_parts", 1),
            ("proposal_geodesic_min_parts", 1),
            ("proposal_geodesic_anchors", 3),
            ("proposal_geodesic_candidates", 1),
            ("q_maxiter_warm", 0),
            ("reloc_rings", 0),
            ("reloc_zoomout_step", 1),
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Integral | np.integer)
                or value < lo
            ):
                raise bad(name, f"an integer >= {lo}")
        for name in ("gamma1", "tol", "reloc_z"):
            if not _is_real(getattr(self, name)) or getattr(self, name) < 0:
                raise bad(name, "a finite number >= 0")
        for name in (
            "proposal_heat_t",
            "init_z",
            "reloc_heat_t",
            "proposal_geodesic_tolerance",
            "proposal_geodesic_spectral_margin",
        ):
            if not _is_real(getattr(self, name)) or getattr(self, name) <= 0:
                raise bad(name, "a finite number > 0")
        for name in ("reloc_blend", "reloc_blend_placed"):
            if not _is_real(getattr(self, name)) or not 0 <= getattr(self, name) <= 1:
                raise bad(name, "a number in [0, 1]")
        if self.init not in ("proposal", "transport", "ones"):
            raise bad("init", "'proposal', 'transport' or 'ones'")
        if not _is_real(self.proposal_geodesic_min_score) or not (
            0 <= self.proposal_geodesic_min_score <= 1
        ):
            raise bad("proposal_geodesic_min_score", "a number in [0, 1]")
        for name in ("proposal_select", "proposal_geodesic", "proposal_geodesic_fallback"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise bad(name, "true or false")
            setattr(self, name, bool(getattr(self, name)))
        knns = self.proposal_select_knn
        if (
            not isinstance(knns, list | tuple)
            or not knns
            or any(
                isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1 for v in knns
            )
        ):
            raise bad("proposal_select_knn", "a non-empty list of integers >= 1")
        self.proposal_select_knn = tuple(int(v) for v in knns)
        times = self.proposal_select_heat_t
        if (
            not isinstance(times, list | tuple)
            or not times
            or any(not _is_real(v) or v <= 0 for v in times)
        ):
            raise bad("proposal_select_heat_t", "a non-empty list of finite numbers > 0")
        self.proposal_select_heat_t = tuple(float(v) for v in times)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _is_real(value: Any) -> bool:
    """A finite real number (Python or numpy), not a bool or a string."""
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real | np.number):
        return False
    return bool(np.isfinite(float(value)))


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
    """Everything :func:`spfc_core.pipeline.match` needs.

    Attributes
    ----------
    solver : SolverConfig
    refine : RefineConfig
    blas_threads : int or None
        BLAS threads during the run (None = leave the library default). One thread by default:
        on a loaded 2-core machine a multi-threaded BLAS made the solver 4–6× slower
        (david, 3 parts: 20 s with one thread vs 94 s), and it competes with the app's
        rendering thread.
    """

    solver: SolverConfig = field(default_factory=SolverConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    blas_threads: int | None = 1

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/TOML-compatible values (tuples become lists), as :meth:`from_dict` reads."""
        return _plain(dataclasses.asdict(self))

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
            raise InputError(
                p, f"invalid {p.suffix.lstrip('.').upper() or 'TOML'}: {exc}"
            ) from None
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
            raise InputError(
                source, f"unknown config key {where!r}; expected one of " + ", ".join(sorted(names))
            )
        if key in _NESTED and dataclasses.is_dataclass(_NESTED[key]):
            kwargs[key] = _from_dict(_NESTED[key], value, source, where + ".")
        else:
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(source, f"invalid {prefix.rstrip('.') or 'config'}: {exc}") from None
