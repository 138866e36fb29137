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
from typing import Any, ClassVar, Literal

from .errors import ConfigError, InputError
from .hamiltonian import HamiltonianConfig
from .madmm import DataTermConfig
from .segmentation import SegmentationConfig
from .validation import (
    CheckedConfig,
    Rule,
    choice,
    flag,
    integer,
    integers,
    nested,
    optional,
    real,
    reals,
    zero_or_integer,
)
from .zoomout import ZoomOutConfig

#: Values of :attr:`RefineConfig.method`: the strategies of :data:`spfc_core.refine.STRATEGIES`.
REFINE_METHODS = ("regzoomout", "zoomout", "icp", "none")

#: SHOT variants (:func:`spfc_core.descriptors.shot`).
SHOT_VARIANTS = ("official", "pfm")
SHOT_SIGNS = ("auto", "signed", "unsigned")


@dataclass
class DescriptorConfig(CheckedConfig):
    """Descriptor choice.

    Attributes
    ----------
    kind : {"shot", "wks"}
        SHOT (352-d for 10 bins) or the Wave Kernel Signature.
    shot_radius : float
        SHOT radius as a fraction of sqrt(area(full)); the same absolute radius on all shapes.
    shot_bins : int
    shot_variant : {"official", "pfm"}
    shot_sign : {"auto", "signed", "unsigned"}
        Whether SHOT bins the cosine of the neighbours' normals (``"signed"``) or its absolute
        value (``"unsigned"``, independent of the normals' signs). ``"auto"``: unsigned for
        every shape of a problem where a shape is a point cloud with estimated normals,
        signed otherwise (:func:`spfc_core.cloud_normals.unsigned_shot_wanted`).
    wks_energies : int
    """

    kind: Literal["shot", "wks"] = "shot"
    shot_radius: float = 0.05
    shot_bins: int = 10
    shot_variant: Literal["official", "pfm"] = "official"
    shot_sign: Literal["auto", "signed", "unsigned"] = "auto"
    wks_energies: int = 100

    RULES: ClassVar[dict[str, Rule]] = {
        "kind": choice("shot", "wks"),
        "shot_radius": real(0.0, lo_open=True),
        "shot_bins": integer(1),
        "shot_variant": choice(*SHOT_VARIANTS),
        "shot_sign": choice(*SHOT_SIGNS),
        "wks_energies": integer(2),
    }


@dataclass
class SolverConfig(CheckedConfig):
    """Algorithm 1 (alternating Q-step and joint z-step).

    The measurements behind the defaults are in BENCHMARKS.md, sections "Localisation" and
    "shrec16-multipart end to end".

    Attributes
    ----------
    k : int
        Number of Laplacian eigenpairs of every shape.
    gamma1 : float
        Weight of the Hamiltonian part regulariser R_part (0 disables it). Default 1, the
        paper's full objective. R_part acts twice: it chooses among region proposals by the
        exact spectrum of each proposed region (``proposal_select``), and it is the
        band-limited term of the z-step (:attr:`HamiltonianConfig.resolve_band`: small parts'
        eigenvalues beyond what the reduced basis resolves are left out). It adds to the
        solver's time (BENCHMARKS.md, "Localisation"); set 0 for speed.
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
        computed exactly (:func:`spfc_core.proposals.select_regions`). Set it False for
        complete, near-isometric pieces (FAUST_r multi-part), where it led to flipped maps.
    proposal_select_knn : tuple of int
    proposal_select_heat_t : tuple of float
    proposal_select_k : int
    proposal_select_min_parts : int
        The choice runs only for problems with at least this many parts (default 2): for one
        piece covering half the shape the candidate regions differ little, the spectrum picks
        the smoother one, and the later steps do worse from it.
    proposal_geodesic : bool
        Place every part as a whole before the descriptor votes
        (:mod:`spfc_core.placement`): anchor matches that agree on geodesic distances, then a
        dense map from the geodesic proximity to the kept anchors; its image density replaces
        the part's vote density. Parts without a placement keep the votes. On by default
        (chosen on the development split, end to end, with ``RefineConfig.placement_start``;
        BENCHMARKS.md, "Localisation"); pairwise problems are unchanged
        (``proposal_geodesic_min_parts``).
    proposal_geodesic_min_parts : int
        The placement runs only for problems with at least this many parts (default 2: the
        pairwise path is unchanged).
    proposal_geodesic_anchors : int
        Anchors per part.
    proposal_geodesic_ensemble : tuple of int
        Anchor counts of several placement runs whose densities are averaged per part
        (:func:`spfc_core.placement.ensemble_placements`: one run's placement is a fragile
        discrete choice that another anchor count can flip); empty = one run with
        ``proposal_geodesic_anchors``. Default (12, 16, 20, 24, 32), chosen on the
        development split (BENCHMARKS.md, 2026-12-24), about 5 CPU s more per problem.
    proposal_geodesic_agree : float
        Only the runs whose density correlates at least this much with the central run's
        (the one closest to the mean) are averaged: runs that put a part elsewhere do not
        blur a placement the others agree on (−1 = average every run). 0.9 chosen on the
        development split and a near-symmetric capsule (tests/test_rematch.py).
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
        default: neutral on the development split, and it costs the 9-setting multi-start.
    proposal_geodesic_spectral_margin : float
        How much better the vote region's spectrum must match before it replaces a placement
        (the spectrum prefers smoother regions, so 1 replaced good placements on the
        development split).
    proposal_radius : {"fixed", "area", "boundary"}
        SHOT radii of the votes and placements. ``"fixed"`` (default): every part uses
        ``descriptors.shot_radius``. ``"area"`` / ``"boundary"``: per-part radii, a factor in
        ``[proposal_radius_floor, 1]`` of the default that shrinks with the part's area or
        with the share of its vertices near its boundary
        (:func:`spfc_core.proposals.part_radius_factors`), so that the support of a small or
        thin piece's descriptors reaches less over its cut. The data term keeps the default
        descriptors.
    proposal_radius_ref : float
        ``"area"``: the area share of ``area(Y)`` from which a part keeps the default radius;
        ``"boundary"``: the largest share of a part's vertices allowed within the radius of
        its boundary.
    proposal_radius_floor : float
        Smallest radius factor.
    proposal_adjacency : float
        ``> 0``: parts placed with a consistency score below
        ``proposal_adjacency_min_score`` (or not placed) have their initial density weighted
        by ``exp(−d / (proposal_adjacency · sqrt(area(X_i))))``, ``d`` the graph distance to
        the confidently placed parts' regions (:func:`spfc_core.proposals.adjacency_prior`:
        all pieces come from one connected partial). 0 = off.
    proposal_adjacency_min_score : float
        Placement score from which a part counts as confidently placed.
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
        Chosen on the development split (BENCHMARKS.md, "Localisation").
    reloc_zoomout : bool
        Upsample each map by a light partial ZoomOut (10 → r_i, subsampled) before taking its
        image for the re-localisation (the raw nearest-neighbour map is noisy near the
        part's boundary).
    reloc_zoomout_step : int
        ZoomOut growth step of that upsampling.
    reloc_z : float
        ``> 0``: soft z-step starts: after each re-localisation a vertex's own row starts at
        ``z = reloc_z`` and the other rows share the rest of the partition of unity (0 = the
        binary ``±init_z`` start, default). From the binary start the z-step changes almost no
        label (``energy_history[i]["z_label_changes"]``); soft starts let it, at about the same
        IoU (BENCHMARKS.md, "Why R_part is neutral in the z-step").
    hint_weight : float
        Weight of the region hints' soft constraint in the z-step
        (:class:`spfc_core.hints.HintPenalty`; a share of area(full), so any units).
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
    proposal_geodesic_ensemble: tuple[int, ...] = (12, 16, 20, 24, 32)
    proposal_geodesic_agree: float = 0.9
    proposal_geodesic_candidates: int = 5
    proposal_geodesic_tolerance: float = 0.15
    proposal_geodesic_min_score: float = 0.3
    proposal_geodesic_fallback: bool = False
    proposal_geodesic_spectral_margin: float = 3.0
    proposal_radius: Literal["fixed", "area", "boundary"] = "fixed"
    proposal_radius_ref: float = 0.5
    proposal_radius_floor: float = 0.5
    proposal_adjacency: float = 0.0
    proposal_adjacency_min_score: float = 0.5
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
    hint_weight: float = 1e3
    descriptors: DescriptorConfig = field(default_factory=DescriptorConfig)
    data: DataTermConfig = field(default_factory=DataTermConfig)
    hamiltonian: HamiltonianConfig = field(default_factory=HamiltonianConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)

    RULES: ClassVar[dict[str, Rule]] = {
        "k": integer(1),
        "gamma1": real(0.0),
        "joint": flag(),
        "max_outer": integer(0),
        "z_maxiter": integer(1),
        "tol": real(0.0),
        "init": choice("proposal", "transport", "ones"),
        "seed": integer(0),
        "proposal_knn": integer(1),
        "proposal_heat_t": real(0.0, lo_open=True),
        "proposal_select": flag(),
        "proposal_select_knn": integers(1),
        "proposal_select_heat_t": reals(0.0),
        "proposal_select_k": integer(1),
        "proposal_select_min_parts": integer(1),
        "proposal_geodesic": flag(),
        "proposal_geodesic_min_parts": integer(1),
        "proposal_geodesic_anchors": integer(3),
        "proposal_geodesic_ensemble": integers(3, allow_empty=True),
        "proposal_geodesic_agree": real(-1.0, 1.0),
        "proposal_geodesic_candidates": integer(1),
        "proposal_geodesic_tolerance": real(0.0, lo_open=True),
        "proposal_geodesic_min_score": real(0.0, 1.0),
        "proposal_geodesic_fallback": flag(),
        "proposal_geodesic_spectral_margin": real(0.0, lo_open=True),
        "proposal_radius": choice("fixed", "area", "boundary"),
        "proposal_radius_ref": real(0.0, lo_open=True),
        "proposal_radius_floor": real(0.0, 1.0, lo_open=True),
        "proposal_adjacency": real(0.0),
        "proposal_adjacency_min_score": real(0.0, 1.0),
        "init_z": real(0.0, lo_open=True),
        "q_maxiter_warm": integer(0),
        "final_q_step": flag(),
        "relocalise": flag(),
        "reloc_heat_t": real(0.0, lo_open=True),
        "reloc_rings": integer(0),
        "reloc_blend": real(0.0, 1.0),
        "reloc_blend_placed": real(0.0, 1.0),
        "reloc_zoomout": flag(),
        "reloc_zoomout_step": integer(1),
        "reloc_z": real(0.0),
        "hint_weight": real(0.0),
        "descriptors": nested(DescriptorConfig),
        "data": nested(DataTermConfig),
        "hamiltonian": nested(HamiltonianConfig),
        "segmentation": nested(SegmentationConfig),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


@dataclass
class RefineConfig(CheckedConfig):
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
    orientation : bool
        After the ZoomOut-type refinement, score the map and its compositions with the
        localised region's extrinsic near-symmetries (descriptor residual + orientation of the
        mapped triangles), refine the best challenger and keep the lower energy
        (:mod:`spfc_core.orientation`): it undoes mirrored and turned maps of near-symmetric
        parts.
    placement_start : bool
        Parts with a geodesic placement (``SolverConfig.proposal_geodesic``) are also refined
        from the placement's own dense map; the refined map with the lower orientation-step
        energy (descriptor residual + orientation) is kept. A second, independent start: the
        solver's map of a near-symmetric part can sit in a partly reversed basin that the
        placement's does not share.
    """

    method: Literal["regzoomout", "zoomout", "icp", "none"] = "regzoomout"
    non_colliding: bool = True
    grow_rings: int = 3
    icp_iters: int = 20
    orientation: bool = True
    placement_start: bool = True
    zoomout: ZoomOutConfig = field(default_factory=ZoomOutConfig)

    RULES: ClassVar[dict[str, Rule]] = {
        "method": choice(*REFINE_METHODS),
        "non_colliding": flag(),
        "grow_rings": integer(0),
        "icp_iters": integer(1),
        "orientation": flag(),
        "placement_start": flag(),
        "zoomout": nested(ZoomOutConfig),
    }


#: Smallest non-zero :attr:`MatchConfig.working_vertices`.
MIN_WORKING_VERTICES = 1000


@dataclass
class MatchConfig(CheckedConfig):
    """Everything :func:`spfc_core.pipeline.match` needs.

    Attributes
    ----------
    solver : SolverConfig
    refine : RefineConfig
    blas_threads : int or None
        BLAS threads during the run (None = leave the library default). One thread by default:
        on a loaded machine a multi-threaded BLAS made the solver several times slower, and it
        competes with the app's rendering thread.
    working_vertices : int
        Working resolution for large inputs (:mod:`spfc_core.resolution`): a full shape with
        more vertices is decimated to this many, and a part more than 3x denser than that
        working full shape is decimated to its density; the maps, indicators and labels are
        then carried back to every input vertex. ``0`` = always match at input resolution.
        Otherwise at least :data:`MIN_WORKING_VERTICES`.
    """

    solver: SolverConfig = field(default_factory=SolverConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    blas_threads: int | None = 1
    working_vertices: int = 10000

    RULES: ClassVar[dict[str, Rule]] = {
        "solver": nested(SolverConfig),
        "refine": nested(RefineConfig),
        "blas_threads": optional(integer(1), "the library default"),
        "working_vertices": zero_or_integer(MIN_WORKING_VERTICES, "match at input resolution"),
    }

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


def _from_dict(cls: type, data: Any, source: str, prefix: str = "") -> Any:
    """Build config class ``cls`` from a table; errors name ``source`` and the dotted key."""
    if not isinstance(data, dict):
        where = prefix.rstrip(".") or "config"
        raise InputError(source, f"{where}: must be a table, got {type(data).__name__}")
    rules: dict[str, Rule] = cls.RULES
    kwargs = {}
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in rules:
            raise InputError(
                source, f"unknown config key {where!r}; expected one of " + ", ".join(sorted(rules))
            )
        sub = rules[key].config
        kwargs[key] = value if sub is None else _from_dict(sub, value, source, where + ".")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(prefix + exc.key, exc.reason, source=source) from None
