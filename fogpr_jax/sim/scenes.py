"""The paper's five deformable scenes as MuJoCo ``flexcomp`` objects held by two grippers.

Each scene is a frozen :class:`SceneConfig` (numbers and structural choices, overridable by
keyword) and :func:`build` turns it into a compiled ``mujoco.MjModel`` plus a :class:`SceneInfo`
(derived, never written back into the config): which flex vertices each gripper holds, which
are the feedback points, and how to read vertex positions straight out of ``qpos``.

Materials are MuJoCo's flex elasticity (``<elasticity young poisson thickness damping>``), so
"stretchable" vs "unstretchable" fabric and a "stiff plastic sheet" differ only in Young's
modulus E and thickness h: membrane stiffness ∝ E·h, bending stiffness ∝ E·h³/12. MuJoCo 4.0
integrates flex elasticity only with ``integrator="discrete"``, which stays stable up to
E ≈ 1e9 Pa at dt = 2 ms here, so no substep hacks are needed.

Grasp: each gripper is a mocap body; every held vertex is tied to it by a ``connect`` equality
(anchor = the vertex offset in the gripper frame), so a gripper translation carries its
vertices rigidly (orientation is held fixed, as in the paper's controller).

Scenes (paper, Sec. VI): ``rolled_towel`` (a thick 3-D flex beam), ``plastic_sheet`` (a stiff
2-D shell), ``peg_in_hole_unstretchable`` / ``peg_in_hole_stretchable`` (hanging fabric, two hole
points must reach two pegs), ``towel_folding`` (a towel lying on the table).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import mujoco
import numpy as np

from fogpr_jax.sim import registry

__all__ = [
    "SceneConfig",
    "SceneInfo",
    "SCENE_NAMES",
    "default_config",
    "build",
    "FLEX_NAME",
    "GRIPPER_NAMES",
    "PEG_NAMES",
]

FLEX_NAME = "object"
GRIPPER_NAMES = ("gripper_0", "gripper_1")
PEG_NAMES = ("peg_0", "peg_1")


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Everything that defines one scene (structural fields fix shapes; numbers are defaults).

    Attributes:
      name: registry name.
      kind: ``"beam"`` (3-D flex, grid ``count`` = (nx, ny, nz)) or ``"shell"`` (2-D flex).
      count: flex grid vertex counts (shell: (nx, ny); beam: (nx, ny, nz)).
      spacing: grid spacing [m].
      pos: position of the grid centre [m].
      vertical: shell hangs in the x-z plane (True) or lies in the x-y plane (False).
      radius: flex collision radius [m].
      mass: total object mass [kg].
      young, poisson, thickness, damping: flex elasticity (E [Pa], ν, h [m], Rayleigh damping).
      grasp: where the two grippers hold the object, a scene-specific keyword (see ``_grasp``).
      n_feedback: number of feedback points (scene-specific placement, see ``_feedback``).
      feedback_margin: grid columns between a held edge and the nearest feedback points (the
        rolled towel and the plastic sheet, whose feedback points span the object between its
        grips; 1: next to the held edge).
      timestep: physics step [s]; substeps: physics steps per control step.
      max_step: max gripper displacement per control step [m].
      goal_steps / goal_settle: control steps of the scripted goal motion / of holding still.
      goal_bias: mean scripted gripper displacement per gripper, ((3,), (3,)) [m].
      goal_magnitude, noise_std, dropout_prob, dropout_burst: defaults of the matching
        EnvParams entries (m, fraction of frames, frames).
      feature_unit: how much the scene's feature moves per metre of gripper motion relative to
        a metric feature (1 for centroids, positions, distances; the towel's histogram moves
        ~10x as much: median 0.05 per 6 mm step). The rollout multiplies the controller's
        ``dx_scale`` by it, so one controller setting serves every scene.
      feature_weights: per-feature weights of the controller's normalisation, one per feature
        dimension (``()``: all 1): feature i enters the model's inputs and queries in units of
        ``dx_scale · feature_unit / feature_weights[i]``, so a heavier feature counts for more
        in the kernel distance and the query. Success is judged on the unweighted feature.
      feature: the scene's feature spec (a ``fogpr_jax.features.make_spec`` name; it also picks
        where the feedback points sit, see ``_feedback``); success_tol: the default success
        tolerance on its feature error. Both default to the scene's entry in
        :data:`fogpr_jax.sim.registry.SCENES`.
      friction: flex sliding friction (towel on the table).
      cone, impratio: MuJoCo's friction cone (``"pyramidal"``, ``"elliptic"``) and the ratio of
        frictional to normal constraint impedance (``<option cone impratio>``; MuJoCo's defaults
        ``"pyramidal"``, 1). Soft contacts let an object under a steady sideways pull creep
        across the table; an elliptic cone with a large ``impratio`` makes static friction
        nearly rigid (the towel folding scene: see its settings below).
      gripper_floor: lowest height [m] a gripper is taken to (the table's top is z = 0 in every
        scene and a robot cannot pass through it); a command that would take a gripper lower
        stops it there (``EnvState.n_floored`` counts those steps). ``None``: no floor.
      gripper_min_gap: closest distance [m] the two grippers are taken to (the simulated arms
        pass through each other, a robot's do not); a command that would bring them closer
        loses the part of each gripper's move toward the other that goes past it
        (``EnvState.n_gapped`` counts those steps). ``None``: no bound.
      settle_time: seconds of physics (grippers still) that give the reset state.
      drag: air drag per unit mass [1/s]: each flex vertex of mass m_i feels f = -drag·m_i·v
        (written into its slide joints' ``dof_damping``, a model field, so the C and Warp
        backends both get it; per unit mass, so a coarser test grid keeps the damping ratio).
        The paper's controller assumes a quasi-static object (the features settle within one
        control step); an undamped hanging fabric is a pendulum (period ~1 s) whose points lag
        a push by 2–3 control steps and keep swinging, so the learned pairs (δx_t, δp_{t-1})
        are wrong. ``drag = 2·sqrt(g/L)`` damps a pendulum of length L critically (fastest
        settling). The C backend's ``mass_scale`` scales it too (it stays per unit mass).
    """

    name: str
    kind: str
    count: tuple
    spacing: float
    pos: tuple = (0.0, 0.0, 0.35)
    vertical: bool = False
    radius: float = 0.004
    mass: float = 0.05
    young: float = 1e5
    poisson: float = 0.3
    thickness: float = 1e-3
    damping: float = 1e-3
    grasp: str = "ends"
    n_feedback: int = 5
    feedback_margin: int = 1
    timestep: float = 0.002
    substeps: int = 20
    max_step: float = 0.01
    goal_steps: int = 20
    goal_settle: int = 10
    goal_bias: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    goal_magnitude: float = 0.05
    noise_std: float = 0.0
    dropout_prob: float = 0.0
    dropout_burst: float = 1.0
    feature_unit: float = 1.0
    feature_weights: tuple = ()
    friction: float = 0.5
    cone: str = "pyramidal"
    impratio: float = 1.0
    gripper_floor: float | None = 0.005
    gripper_min_gap: float | None = None
    settle_time: float = 1.0
    feature: str = ""
    success_tol: float = registry.METRIC_TOL
    solref_grasp: float = 0.01
    drag: float = 0.0

    def __post_init__(self):
        # A config's list (or one number): a tuple of floats keeps the config hashable.
        w = self.feature_weights
        object.__setattr__(self, "feature_weights",
                           tuple(float(v) for v in (w if isinstance(w, (list, tuple)) else [w])))

    def replace(self, **overrides: Any) -> "SceneConfig":
        unknown = set(overrides) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(
                f"unknown scene override(s) {sorted(unknown)} for scene {self.name!r}; "
                f"valid keys: {[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **overrides)

    @property
    def control_dt(self) -> float:
        return self.timestep * self.substeps


_DEFAULTS = {
    # A rolled towel: a 0.52 m x 8 cm strap, 3 vertices wide, whose shell thickness (2 cm) gives
    # it a thick rope's bending stiffness E*h^3/12 while E*h keeps it from stretching. (A 3-D flex
    # beam, kind="beam", also works but MuJoCo warns of an ill-conditioned M+K above E = 1e5.)
    "rolled_towel": SceneConfig(
        name="rolled_towel", kind="shell", count=(13, 3), spacing=0.04, mass=0.3,
        young=1e6, poisson=0.3, thickness=0.02, damping=2e-3, radius=0.006, grasp="ends",
        n_feedback=5,
        goal_bias=((0.06, 0.0, 0.03), (-0.06, 0.0, 0.03)),
        # Quasi-static (see peg_in_hole below): at 2 ms x 20 the strap follows a 5 mm push by
        # 27 % within the control step and rings after (30 % of a step two steps after a stop);
        # 5 ms x 20 (0.1 s, the same 20 physics steps per control step) with light drag follows
        # by ~70 % and settles in the next step. (10 ms follows by 90 %, but there 50 CG
        # iterations leave the state sensitive at 1e-7 to round-off in the inputs.)
        drag=2.5, timestep=0.005,
    ),
    # A plastic sheet: E·h large (no stretch) with bending E·h³/12 small enough to bend.
    "plastic_sheet": SceneConfig(
        name="plastic_sheet", kind="shell", count=(9, 6), spacing=0.04, mass=0.05,
        young=2e8, poisson=0.35, thickness=5e-4, damping=1e-3, grasp="short_edges",
        n_feedback=25,
        goal_bias=((0.05, 0.0, 0.0), (-0.05, 0.0, 0.0)),
        # As the rolled towel (0.1 s control steps, light drag: 36 % -> ~80 % of a push within
        # its control step), but in 2.5 ms physics steps: at 5 ms the bent sheet held still
        # kept swinging by itself (centroid x ±2-4 mm at a period of 3-4 control steps for 20 s
        # in closed loop, the grippers still), a self-sustained oscillation of the integrator
        # that no controller could hold within 5 mm; at 2.5 ms it settles (tests/sim/test_env.py).
        drag=2.5, timestep=0.0025, substeps=40,
    ),
    # Hanging fabric held at its top corners; two hole points near the bottom edge.
    # Quasi-static settings: the fabric (L ≈ 0.24 m) swings with sqrt(g/L) ≈ 6.4 rad/s, so
    # drag = 13/s ≈ 2·sqrt(g/L) is critical damping (settling time
    # constant 1/ω ≈ 0.16 s), and a 0.5 s control period (10 ms × 50) lets the hole points
    # settle to ~80 % within the step of a push. The discrete integrator is stable at 10 ms here
    # (no contacts), so this costs 50 physics steps per control step (the default: 2 ms × 20).
    "peg_in_hole_unstretchable": SceneConfig(
        name="peg_in_hole_unstretchable", kind="shell", count=(9, 9), spacing=0.03,
        vertical=True, pos=(0.0, 0.0, 0.45), mass=0.03, young=1e6, poisson=0.3,
        thickness=1e-3, damping=1e-3, grasp="top_corners", n_feedback=2,
        goal_bias=((0.0, 0.04, 0.0), (0.0, 0.04, 0.0)),
        drag=13.0, timestep=0.01, substeps=50, settle_time=3.0,
    ),
    "peg_in_hole_stretchable": SceneConfig(
        name="peg_in_hole_stretchable", kind="shell", count=(9, 9), spacing=0.03,
        vertical=True, pos=(0.0, 0.0, 0.45), mass=0.03, young=1e4, poisson=0.3,
        thickness=1e-3, damping=1e-3, grasp="top_corners", n_feedback=2,
        goal_bias=((-0.02, 0.04, 0.0), (0.02, 0.04, 0.0)),
        drag=13.0, timestep=0.01, substeps=50, settle_time=3.0,
    ),
    # A towel lying on the table, held at the two corners of its near edge; folding lifts them.
    # Its feature: three points of the flap (``_feedback``); the paper's 135-bin histogram is
    # ``feature="extended_fpfh"`` (then ``feature_unit=10``, ``success_tol=HISTOGRAM_TOL``).
    # Friction that holds: with MuJoCo's pyramidal cone the soft contacts let the part lying on
    # the table creep away under the flap's push, steadily, for as long as the grippers held
    # (after a goal fold: up to 48 mm in 100 held steps, 0.7 mm per 10 at the end), so a goal
    # was a snapshot of a moving towel; an elliptic cone with impratio 100 makes static friction
    # nearly rigid (1.5 mm, 0.13 mm per 10; benchmarks/bench_towel_hold.py). Quasi-static as the
    # rolled towel (drag 2.5/s, 5 ms x 20: the flap hanging from the grippers follows a push by
    # ~90 % within the step).
    "towel_folding": SceneConfig(
        name="towel_folding", kind="shell", count=(9, 9), spacing=0.04, pos=(0.0, 0.0, 0.006),
        mass=0.05, young=5e4, poisson=0.3, thickness=1e-3, damping=1e-3, radius=0.005,
        grasp="near_corners", n_feedback=3,
        goal_bias=((0.12, 0.0, 0.08), (0.12, 0.0, 0.08)),
        cone="elliptic", impratio=100.0, drag=2.5, timestep=0.005,
    ),
}

# The feature spec and tolerance of each scene come from the one table of scene names.
_DEFAULTS = {n: c.replace(feature=registry.SCENES[n].feature, success_tol=registry.SCENES[n].tol)
             for n, c in _DEFAULTS.items()}

SCENE_NAMES = tuple(_DEFAULTS)


def default_config(name: str, **overrides: Any) -> SceneConfig:
    """The default :class:`SceneConfig` of scene ``name``, with keyword overrides applied."""
    if name not in _DEFAULTS:
        raise KeyError(f"unknown scene {name!r}; registered scenes: {list(SCENE_NAMES)}")
    return _DEFAULTS[name].replace(**overrides)


class SceneInfo(NamedTuple):
    """Derived facts about a compiled scene (all host-side numpy / Python).

    Attributes:
      n_points: number of flex vertices (the object's point cloud).
      vert_qposadr: (n_points,) qpos address of each vertex's first slide joint.
      vert_offset: (n_points, 3) vertex world position at qpos = 0.
      grasp_idx: per gripper, the tuple of held vertex indices.
      feedback_idx: indices of the feedback points into the cloud.
      feature_kwargs: feature options, indices into the *feedback* set.
      gripper_mocap: (n_grippers,) mocap ids of the grippers.
      gripper_home: (n_grippers, 3) gripper start positions.
      edges: (n_edges, 2) flex edge vertex pairs (for strain measurements).
    """

    n_points: int
    vert_qposadr: np.ndarray
    vert_offset: np.ndarray
    grasp_idx: tuple
    feedback_idx: tuple
    feature_kwargs: dict
    gripper_mocap: np.ndarray
    gripper_home: np.ndarray
    edges: np.ndarray


def _flex_xml(cfg: SceneConfig) -> str:
    if cfg.kind == "beam":
        if len(cfg.count) != 3:
            raise ValueError(f"beam scenes need count=(nx, ny, nz), got {cfg.count}")
        count = " ".join(str(c) for c in cfg.count)
        elast = f'<elasticity young="{cfg.young}" poisson="{cfg.poisson}" damping="{cfg.damping}"/>'
        dim = 3
        sp = f"{cfg.spacing} {0.8 * cfg.spacing} {0.8 * cfg.spacing}"
    elif cfg.kind == "shell":
        if len(cfg.count) != 2:
            raise ValueError(f"shell scenes need count=(nx, ny), got {cfg.count}")
        count = f"{cfg.count[0]} {cfg.count[1]} 1"
        elast = (
            f'<elasticity young="{cfg.young}" poisson="{cfg.poisson}" thickness="{cfg.thickness}" '
            f'damping="{cfg.damping}" elastic2d="both"/>'
        )
        dim = 2
        sp = f"{cfg.spacing} {cfg.spacing} {cfg.spacing}"
    else:
        raise ValueError(f"kind must be 'beam' or 'shell', got {cfg.kind!r}")
    euler = ' euler="90 0 0"' if cfg.vertical else ""
    pos = " ".join(str(p) for p in cfg.pos)
    return (
        f'<flexcomp name="{FLEX_NAME}" type="grid" count="{count}" spacing="{sp}" pos="{pos}"{euler} '
        f'radius="{cfg.radius}" dim="{dim}" mass="{cfg.mass}" rgba="0.85 0.55 0.3 1">'
        f"{elast}"
        f'<contact selfcollide="none" friction="{cfg.friction}" condim="3"/>'
        f"</flexcomp>"
    )


def _cone(cfg: SceneConfig) -> str:
    """The option's friction-cone attributes (none at MuJoCo's defaults: the same model)."""
    if cfg.cone not in ("pyramidal", "elliptic"):
        raise ValueError(f"cone must be 'pyramidal' or 'elliptic', got {cfg.cone!r} "
                         f"(scene {cfg.name!r})")
    if not float(cfg.impratio) >= 1.0:
        raise ValueError(f"impratio must be >= 1, got {cfg.impratio} (scene {cfg.name!r})")
    if cfg.cone == "pyramidal" and float(cfg.impratio) == 1.0:
        return ""
    return f' cone="{cfg.cone}" impratio="{float(cfg.impratio)}"'


def _base_xml(cfg: SceneConfig) -> str:
    g = "".join(
        f'<body name="{n}" mocap="true" pos="0 0 0.5">'
        f'<geom type="box" size="0.012 0.012 0.012" rgba="0.2 0.3 0.8 1" contype="0" conaffinity="0"/>'
        f"</body>"
        for n in GRIPPER_NAMES
    )
    pegs = ""
    if cfg.feature == "two_points":
        # Non-colliding peg markers, placed at the goal by the renderer (see env.py).
        pegs = "".join(
            f'<body name="{n}" mocap="true" pos="0 0 -1"><geom type="cylinder" size="0.004 0.03" '
            f'euler="90 0 0" rgba="0.2 0.7 0.2 1" contype="0" conaffinity="0"/></body>'
            for n in PEG_NAMES
        )
    return f"""<mujoco model="{cfg.name}">
  <option timestep="{cfg.timestep}" solver="CG" iterations="50" integrator="discrete"{_cone(cfg)}>
    <flag autoreset="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.85 0.9 1" rgb2="0.45 0.55 0.7" width="32" height="32"/>
  </asset>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="1 1 0.05" rgba="0.8 0.8 0.8 1"/>
    {g}{pegs}
    {_flex_xml(cfg)}
  </worldbody>
</mujoco>"""


def _grid_coords(v: np.ndarray, cfg: SceneConfig) -> np.ndarray:
    """Integer grid coordinates (n, 3) of rest vertex positions v (n, 3) in the object frame."""
    local = v - np.asarray(cfg.pos)
    if cfg.vertical:  # euler 90 about x maps local y -> world z
        local = local[:, [0, 2, 1]]
    if cfg.kind == "beam":
        sp = np.array([cfg.spacing, 0.8 * cfg.spacing, 0.8 * cfg.spacing])
    else:
        sp = np.array([cfg.spacing, cfg.spacing, 1.0])
    ij = np.rint((local - local.min(0)) / sp).astype(int)
    return ij


def _select(ij: np.ndarray, **fixed: int) -> tuple:
    ax = {"x": 0, "y": 1, "z": 2}
    ok = np.ones(len(ij), bool)
    for k, val in fixed.items():
        ok &= ij[:, ax[k]] == val
    return tuple(int(i) for i in np.flatnonzero(ok))


def _grasp(cfg: SceneConfig, ij: np.ndarray) -> tuple:
    nx, ny = int(ij[:, 0].max()), int(ij[:, 1].max())
    if cfg.grasp == "ends":  # both beam ends, whole cross-section
        return _select(ij, x=0), _select(ij, x=nx)
    if cfg.grasp == "short_edges":  # the two short edges of a sheet, whole edge
        return _select(ij, x=0), _select(ij, x=nx)
    if cfg.grasp == "top_corners":  # hanging fabric: top row, two corners
        return _select(ij, x=0, y=ny), _select(ij, x=nx, y=ny)
    if cfg.grasp == "near_corners":  # towel on table: the two corners of the x = 0 edge
        return _select(ij, x=0, y=0), _select(ij, x=0, y=ny)
    raise ValueError(f"unknown grasp {cfg.grasp!r}")


def _feedback(cfg: SceneConfig, ij: np.ndarray) -> tuple[tuple, dict]:
    nx, ny = int(ij[:, 0].max()), int(ij[:, 1].max())
    m = int(cfg.feedback_margin)
    if not 0 <= m < nx / 2:
        raise ValueError(f"feedback_margin must be in [0, {(nx - 1) // 2}] grid columns for scene "
                         f"{cfg.name!r} ({nx + 1} columns), got {cfg.feedback_margin}")
    if cfg.feature == "centroid_pair_distance":
        # One vertex per cross-section, evenly along the towel between the grips.
        xs = np.unique(np.rint(np.linspace(m, nx - m, cfg.n_feedback)).astype(int))
        mid = int(ij[:, 1].max()) // 2
        idx = tuple(_select(ij, x=int(x), y=mid, z=0)[0] for x in xs)
        return idx, {"pair": (0, len(idx) - 1)}
    if cfg.feature in ("centroid_surface_variation", "centroid_root_surface_variation",
                       "centroid_surface_variation_offset"):
        k = int(round(np.sqrt(cfg.n_feedback)))
        xs = np.unique(np.rint(np.linspace(m, nx - m, k)).astype(int))
        ys = np.unique(np.rint(np.linspace(0, ny, k)).astype(int))
        idx = tuple(_select(ij, x=int(x), y=int(y))[0] for x in xs for y in ys)
        # Surface variation around the sheet's centre, over smooth weights (biweight, R = 3.5 mean
        # spacings) rather than the spec's default kNN of 10: four of the centre's neighbours on
        # this grid are equidistant at the 10th place, and which two a kNN takes flips with
        # sub-micrometre noise (a jump of ~5 % of σ; under 0.3 mm of noise a bias of ±3e-3 and a
        # std of 1-4e-3, against the 5e-3 tolerance). R = 3.5 keeps ~5 effective points here
        # (3 make σ valid; R = 3 kept ~3.5 and lost validity under noise). Trials: README ("The
        # sheet's surface variation had jumps"), benchmarks/results/sheet_neighbourhood_tuning.json.
        kw = {"point": len(idx) // 2, "neighbourhood": {"kind": "adaptive", "radius": 3.5}}
        if cfg.feature == "centroid_surface_variation_offset":
            # The offset of the two outer columns of feedback points (next to the grippers):
            # their relative height and sideways shift, which the centroid and σ barely see.
            kw["groups"] = (tuple(range(len(ys))), tuple(range(len(idx) - len(ys), len(idx))))
        return idx, kw
    if cfg.feature == "two_points":
        # Two hole points one row above the bottom edge, a quarter in from each side.
        xa, xb = int(round(nx / 4)), int(round(3 * nx / 4))
        idx = (_select(ij, x=xa, y=1)[0], _select(ij, x=xb, y=1)[0])
        return idx, {"points": (0, 1)}
    if cfg.feature == "point_positions" and cfg.grasp == "near_corners":
        # A fold's flap: n_feedback vertices evenly along the row feedback_margin in from the
        # held (near) edge, from feedback_margin columns in from one side to as far in from the
        # other. The flap lifts and turns over with them, so their positions pin the fold where
        # the towel's histogram does not; rows further in go under the flap (a camera above
        # loses them), the held edge's middle hangs between the grippers and sags or buckles,
        # and the columns at the sides sit under the YuMi's wrists.
        ys = np.unique(np.rint(np.linspace(m, ny - m, cfg.n_feedback)).astype(int))
        idx = tuple(_select(ij, x=m, y=int(y))[0] for y in ys)
        return idx, {"points": tuple(range(len(idx)))}
    if cfg.feature == "point_positions" and cfg.grasp == "short_edges":
        # A sheet held at its short edges: n_feedback // 2 columns evenly from feedback_margin
        # columns in from one held edge to as far from the other, each at the rows next to the
        # two free edges (1 and ny - 1): the ends' positions give the grippers' gap, tilt and
        # twist, the middle column the bend.
        if cfg.n_feedback < 4 or cfg.n_feedback % 2:
            raise ValueError(f"feature 'point_positions' on a sheet held at its short edges needs an "
                             f"even n_feedback >= 4 (columns x 2 rows), got {cfg.n_feedback}")
        xs = np.unique(np.rint(np.linspace(m, nx - m, cfg.n_feedback // 2)).astype(int))
        idx = tuple(_select(ij, x=int(x), y=y)[0] for x in xs for y in (1, ny - 1))
        return idx, {"points": tuple(range(len(idx)))}
    if cfg.feature == "extended_fpfh":
        return tuple(range(len(ij))), {}
    if cfg.feature == "point_positions":
        raise ValueError(f"feature 'point_positions' places its feedback points on a towel held at "
                         f"its near corners (grasp='near_corners') or a sheet held at its short "
                         f"edges (grasp='short_edges'); scene {cfg.name!r} has grasp={cfg.grasp!r}")
    raise ValueError(f"unknown feature {cfg.feature!r}")


def build(cfg: SceneConfig) -> tuple[mujoco.MjModel, SceneInfo, mujoco.MjSpec]:
    """Compile a scene.

    Args:
      cfg: the scene config.
    Returns:
      (model, info, spec): the compiled MjModel, derived :class:`SceneInfo`, and the MjSpec
      (for attaching a robot or rendering variants).
    """
    spec = mujoco.MjSpec.from_string(_base_xml(cfg))
    m = spec.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    v = d.flexvert_xpos.copy()
    ij = _grid_coords(v, cfg)
    grasp = _grasp(cfg, ij)
    fb, fkw = _feedback(cfg, ij)
    home = np.stack([v[list(g)].mean(0) for g in grasp])
    for gi, (gname, verts) in enumerate(zip(GRIPPER_NAMES, grasp)):
        spec.body(gname).pos = home[gi]
        for vi in verts:
            eq = spec.add_equality()
            eq.type = mujoco.mjtEq.mjEQ_CONNECT
            eq.objtype = mujoco.mjtObj.mjOBJ_BODY
            eq.name1 = gname
            eq.name2 = f"{FLEX_NAME}_{vi}"
            eq.data[0:3] = v[vi] - home[gi]
            eq.solref = [cfg.solref_grasp, 1.0]
    if cfg.drag < 0:
        raise ValueError(f"drag must be >= 0 [1/s], got {cfg.drag}")
    m = spec.compile()
    d = mujoco.MjData(m)
    bodies = m.flex_vertbodyid[m.flex_vertadr[0] : m.flex_vertadr[0] + m.flex_vertnum[0]]
    qadr = m.jnt_qposadr[m.body_jntadr[bodies]]
    if not np.all(m.body_jntnum[bodies] == 3):
        raise RuntimeError("expected 3 slide joints per flex vertex (flexcomp dof='full')")
    if cfg.drag:
        # MuJoCo 4's compiler rejects joint damping on flex vertex bodies, but the smooth
        # dynamics apply model.dof_damping to every dof: write it into the compiled model and
        # re-derive the constants (mj_setConst), as the C backend does for materials.
        dofs = m.jnt_dofadr[m.body_jntadr[bodies]][:, None] + np.arange(3)
        m.dof_damping[dofs.ravel()] = cfg.drag * np.repeat(m.body_mass[bodies], 3)
        mujoco.mj_setConst(m, d)
    mujoco.mj_forward(m, d)
    offset = d.flexvert_xpos - d.qpos[qadr[:, None] + np.arange(3)]
    mocap = np.array([m.body_mocapid[m.body(n).id] for n in GRIPPER_NAMES])
    info = SceneInfo(
        n_points=int(m.flex_vertnum[0]),
        vert_qposadr=qadr.astype(np.int32),
        vert_offset=offset,
        grasp_idx=grasp,
        feedback_idx=fb,
        feature_kwargs=fkw,
        gripper_mocap=mocap,
        gripper_home=home,
        edges=m.flex_edge.copy(),
    )
    return m, info, spec
