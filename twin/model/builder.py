"""MjSpec builder: parameters -> the MJCF catheter (``catheter.xml``) and its rig (``scene.xml``).

The tube is a chain of rigid links joined by hinge pairs (mujoco-modeling.md 3, 5):

* N joint pairs at arc lengths (j - 1/2) l, l = L / N, so the first and last links are half-length
  ("mid" layout: tip error O(1/N^2) instead of O(1/N) for a pure moment);
* each hinge has stiffness k = E I / l (the discrete Euler-Bernoulli beam) and stiffness-proportional
  damping b = tau k;
* each link carries the hollow-tube inertia plus the mass of the sleeves and wires riding on it;
* four tendons ``xz+, xz-, yz+, yz-`` at offset a. By default (``tendon.routing = "fixed"``) MuJoCo
  fixed tendons: a wire's length is l_0 - a times the sum of its plane's joint angles towards it,
  thesis 2.9 (l = l_0 - a theta) exactly, so the moment a P is the same on every joint and the chain
  settles to the arc. ``routing = "sites"`` builds spatial tendons from the base through two sites
  per link, a gap d = factor * a * tan(theta_max / (2 N)) from each joint (closer sites lock on the
  concave side, farther sites over-bend), ending at the tip: 1.45x the cost of ``mj_step`` and 0.3
  deg over-bent at 90 deg (docs/decisions.md 2026-12-20);
* tendon forces enter MuJoCo two ways, both present in the model: a ``motor`` actuator per tendon
  (gear -1, so ``ctrl`` = tension in N, pulling), and the tendon's own spring
  (``tendon_stiffness``, deadband ``tendon_lengthspring``), zero in the file and set each HRNN update
  by the SMA loop (architecture.md; docs/decisions.md says which one the loop uses).

Multi-segment catheters (thesis future work 3): ``build_catheter_spec(params, segments=2)`` splits
the N joint pairs into consecutive segments, each bent by its own four tendons (``xz+.1`` ... for the
proximal one, ``xz+.2`` ... for the next; the distal segment's tendons run through the proximal
one), with a frame site ``segment_<k>_end`` where each segment ends. The custom numeric
``catheter_segment_joints`` lists the joint pairs of each segment, so a solver reads the segment
count from the model. The simulated plant (``twin.sim``) drives one segment; the multi-segment
model serves inverse kinematics (``controllers/ik.py``).

The rig (``scene.xml``) adds the two cameras, white backdrops, lights and the black base clamp; it
includes ``catheter.xml`` so the catheter file stays usable on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from twin.errors import ModelError
from twin.params import TENDON_NAMES, CameraParams, TwinParams

__all__ = [
    "MODEL_DIR",
    "SEGMENT_JOINTS_NUMERIC",
    "segment_joint_counts",
    "segment_tendon_names",
    "ChainLayout",
    "chain_layout",
    "build_catheter_spec",
    "build_scene_spec",
    "catheter_xml",
    "scene_xml",
    "write_model_files",
    "compile_scene",
    "camera_axes",
]

MODEL_DIR = Path("models") / "catheter"
"""Where ``catheter-twin model build`` writes by default: relative to the current folder, so run
from the repository root it regenerates the committed ``models/catheter`` files."""

SEGMENT_JOINTS_NUMERIC = "catheter_segment_joints"
"""Custom numeric of the catheter model: the number of joint pairs of each segment, base first."""


def segment_joint_counts(n_pairs: int, segments: int) -> tuple[int, ...]:
    """Joint pairs per segment: as equal as possible, the remainder to the distal segments."""
    if not (isinstance(segments, int) and 1 <= segments <= n_pairs // 2):
        raise ModelError(
            f"segments = {segments!r}: allowed 1..{n_pairs // 2} for {n_pairs} joint pairs"
        )
    base, extra = divmod(n_pairs, segments)
    return tuple(base + (1 if k >= segments - extra else 0) for k in range(segments))


def segment_tendon_names(segments: int) -> list[tuple[str, ...]]:
    """Tendon names per segment: ``xz+ ... yz-`` for one segment, ``xz+.1 ... yz-.2`` for two."""
    if segments == 1:
        return [tuple(TENDON_NAMES)]
    return [tuple(f"{t}.{k + 1}" for t in TENDON_NAMES) for k in range(segments)]


# Tendon directions in the base frame: xz+ at +x, xz- at -x, yz+ at +y, yz- at -y (architecture.md).
TENDON_DIRECTIONS: dict[str, tuple[float, float]] = {
    "xz+": (1.0, 0.0),
    "xz-": (-1.0, 0.0),
    "yz+": (0.0, 1.0),
    "yz-": (0.0, -1.0),
}

# Identity marks on the backdrops: (right, up) as fractions of the half image width / height.
ID_MARK_IMAGE_POSITIONS: dict[str, tuple[float, float]] = {
    "cam_xz": (0.8, 0.8),
    "cam_yz": (-0.8, 0.8),
}
ID_MARK_SIZE_M = 0.006

WHITE = (1.0, 1.0, 1.0, 1.0)
BLACK = (0.02, 0.02, 0.02, 1.0)


@dataclass(frozen=True)
class ChainLayout:
    """Derived numbers of the discretised tube."""

    n_segments: int
    segment_m: float
    """l = L / N, the distance between joints [m]."""
    joint_stiffness_nm_rad: float
    """k = E I / l [N m / rad]."""
    joint_damping_nms_rad: float
    """b = tau k [N m s / rad]."""
    site_gap_m: float
    """Distance of each tendon site from its joint [m]."""
    mass_per_length_kg_m: float
    """Tube + sleeves + wires [kg/m]."""
    link_lengths_m: tuple[float, ...]
    """N + 1 links: l/2, l, ..., l, l/2."""


def chain_layout(params: TwinParams) -> ChainLayout:
    """The discretisation of ``params`` (see the module docstring for the rules)."""
    tube, tendon, sim = params.tube, params.tendon, params.sim
    n = sim.n_segments
    seg = tube.length_m / n
    k = tube.bending_stiffness_nm2 / seg
    theta_max = math.radians(tendon.theta_max_deg)
    gap = tendon.site_gap_factor * tendon.offset_m * math.tan(theta_max / (2.0 * n))
    if gap >= 0.25 * seg:
        raise ModelError(
            f"tendon site gap {gap * 1e3:.3f} mm exceeds a quarter of the {seg * 1e3:.3f} mm "
            f"segment: lower tendon.site_gap_factor or tendon.theta_max_deg, or fewer segments"
        )
    links = (seg / 2.0,) + (seg,) * (n - 1) + (seg / 2.0,)
    return ChainLayout(
        n_segments=n,
        segment_m=seg,
        joint_stiffness_nm_rad=k,
        joint_damping_nms_rad=sim.damping_time_constant_s * k,
        site_gap_m=gap,
        mass_per_length_kg_m=_assembly_mass_per_length(params),
        link_lengths_m=links,
    )


def _assembly_mass_per_length(params: TwinParams) -> float:
    """Tube wall + four PTFE sleeves + four SMA wires [kg/m] (Table 2.1 densities)."""
    s = params.sleeve
    sleeve_area = math.pi * (s.outer_radius_m**2 - s.inner_radius_m**2)
    return (
        params.tube.mass_per_length_kg_m
        + 4.0 * sleeve_area * s.density_kg_m3
        + 4.0 * params.tendon.area_m2 * params.sma.density_kg_m3
    )


def _set_tube_inertia(body: mujoco.MjsBody, length: float, params: TwinParams, mu: float) -> None:
    """Hollow-cylinder inertia of a link of ``length`` (tube radii, assembly mass)."""
    ro = params.tube.outer_diameter_m / 2.0
    ri = params.tube.inner_diameter_m / 2.0
    m = mu * length
    r2 = ro * ro + ri * ri
    transverse = m * (r2 / 4.0 + length * length / 12.0)
    body.explicitinertial = True
    body.mass = m
    body.ipos = [0.0, 0.0, length / 2.0]
    body.inertia = [transverse, transverse, m * r2 / 2.0]


@dataclass(frozen=True)
class CatheterClasses:
    """The default classes of ``catheter.xml`` (menagerie habit): what many elements share.

    Attributes:
        visual: massless, contact-free white capsules in geom group 1 (the tube and its assembly).
        bend: the hinge of a link pair, with the beam's stiffness k = EI/l and damping tau k.
        tendon_site: the two routing sites per link and tendon of the ``sites`` routing (group 5,
            hidden by default).
        frame_site: the named frames ``base``, ``tip``, ``tip_marker`` (group 4).
        sma_tendon: the four tendons (group 5).
        tension: the tendon motors (ctrl = tension [N], pulling).
    """

    visual: mujoco.MjsDefault
    bend: mujoco.MjsDefault
    tendon_site: mujoco.MjsDefault
    frame_site: mujoco.MjsDefault
    sma_tendon: mujoco.MjsDefault
    tension: mujoco.MjsDefault


def _add_catheter_classes(
    spec: mujoco.MjSpec, lay: ChainLayout, params: TwinParams
) -> CatheterClasses:
    main = spec.default
    visual = spec.add_default("visual", main)
    visual.geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = 1
    visual.geom.mass = 0
    visual.geom.material = "catheter_white"
    bend = spec.add_default("bend", main)
    bend.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    bend.joint.stiffness[0] = lay.joint_stiffness_nm_rad
    bend.joint.damping[0] = lay.joint_damping_nms_rad
    tendon_site = spec.add_default("tendon_site", main)
    tendon_site.site.size = [0.0001, 0, 0]
    tendon_site.site.group = 5
    frame_site = spec.add_default("frame_site", main)
    frame_site.site.size = [0.0005, 0, 0]
    frame_site.site.group = 4
    sma_tendon = spec.add_default("sma_tendon", main)
    sma_tendon.tendon.width = 0.00015
    sma_tendon.tendon.rgba = [0.8, 0.3, 0.2, 1]
    sma_tendon.tendon.group = 5
    tension = spec.add_default("tension", main)
    tension.actuator.gear[0] = -1.0  # positive ctrl pulls: ctrl = tension [N]
    tension.actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    tension.actuator.ctrlrange = [0.0, 2.0 * params.tendon.max_tension_n]
    return CatheterClasses(visual, bend, tendon_site, frame_site, sma_tendon, tension)


def _add_visual_capsule(
    body: mujoco.MjsBody, cls: mujoco.MjsDefault, name: str, length: float, radius: float
) -> None:
    """A massless, contact-free white capsule (class ``visual``) along z from 0 to ``length``."""
    body.add_geom(cls, name=name, fromto=[0, 0, 0, 0, 0, length], size=[radius, 0, 0])


def build_catheter_spec(params: TwinParams, segments: int = 1) -> mujoco.MjSpec:
    """The catheter alone: options, the link chain, tendon sites, tendons and actuators.

    Args:
        params: All parameters.
        segments: Independently bent segments, each with its own four tendons (see the module).
    """
    lay = chain_layout(params)
    counts = segment_joint_counts(lay.n_segments, segments)
    # the last joint pair of each segment; the segment ends half a link after it (mid layout)
    ends = [sum(counts[: k + 1]) for k in range(segments)]
    names = segment_tendon_names(segments)
    a = params.tendon.offset_m
    fixed = params.tendon.routing == "fixed"
    spec = mujoco.MjSpec()
    spec.modelname = "catheter"
    spec.compiler.autolimits = True
    opt = spec.option
    opt.timestep = params.sim.timestep_s
    opt.integrator = {
        "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[params.sim.integrator]
    opt.gravity = list(params.rig.gravity_vector_m_s2)
    opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # the tube touches nothing

    classes = _add_catheter_classes(spec, lay, params)
    white = spec.add_material(name="catheter_white", rgba=list(WHITE))
    white.specular = 0.1
    black = spec.add_material(name="marker_black", rgba=list(BLACK))
    black.specular = 0.0

    body_r = params.rig.body_outer_diameter_m / 2.0
    tube_r = params.tube.outer_diameter_m / 2.0
    marker_r = params.rig.tip_marker_diameter_m / 2.0

    base = spec.worldbody.add_body(name="catheter_base")
    base.add_site(classes.frame_site, name="base", pos=[0, 0, 0])
    parent = base
    sites: dict[str, list[str]] = {t: [] for group in names for t in group}
    n_links = len(lay.link_lengths_m)
    for i, length in enumerate(lay.link_lengths_m):
        pos = [0.0, 0.0, 0.0] if i == 0 else [0.0, 0.0, lay.link_lengths_m[i - 1]]
        body = parent.add_body(name=f"link_{i:02d}", pos=pos)
        _set_tube_inertia(body, length, params, lay.mass_per_length_kg_m)
        if i > 0:
            # Alternate the order of the pair from link to link: a fixed order makes the chain
            # favour one plane at large combined bends (phi off by 0.13 deg at theta = 42 deg).
            pair = (("xz", [0.0, 1.0, 0.0]), ("yz", [-1.0, 0.0, 0.0]))
            for axis_name, axis in pair if i % 2 else pair[::-1]:
                body.add_joint(classes.bend, name=f"bend_{axis_name}_{i:02d}", axis=axis)
        _add_visual_capsule(body, classes.visual, f"tube_{i:02d}", length, tube_r)
        # The white assembly stops short of the tip so that no part of it can hide the black tip
        # ball from a side view: its cap ends where the ball begins (only the bare tube joins them).
        body_end = length - marker_r - body_r if i == n_links - 1 else length
        if body_end > 1e-5:  # a ball larger than the last link leaves that link bare
            _add_visual_capsule(body, classes.visual, f"body_{i:02d}", body_end, body_r)
        first, last = i == 0, i == n_links - 1
        for group, end in zip(names, ends, strict=True):
            if fixed or i > end:
                continue
            # a segment's tendons end mid-link after its last joint (the tip for the last one)
            end_z = length if last else (length / 2.0 if i == end else length - lay.site_gap_m)
            zs = [0.0 if first else lay.site_gap_m, end_z]
            for t, base_name in zip(group, TENDON_NAMES, strict=True):
                dx, dy = TENDON_DIRECTIONS[base_name]
                for k, z in enumerate(zs):
                    name = f"{t}_{i:02d}{'ab'[k]}"
                    body.add_site(classes.tendon_site, name=name, pos=[a * dx, a * dy, z])
                    sites[t].append(name)
        for k, end in enumerate(ends[:-1]):
            if i == end:
                body.add_site(
                    classes.frame_site, name=f"segment_{k + 1}_end", pos=[0, 0, length / 2]
                )
        if last:
            body.add_site(classes.frame_site, name="tip", pos=[0, 0, length])
            body.add_site(classes.frame_site, name="tip_marker", pos=[0, 0, length])
            body.add_geom(
                classes.visual,
                name="tip_marker",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                pos=[0, 0, length],
                size=[marker_r, 0, 0],
                material="marker_black",
            )
        parent = body

    for group, end in zip(names, ends, strict=True):
        for t, base_name in zip(group, TENDON_NAMES, strict=True):
            ten = spec.add_tendon(classes.sma_tendon, name=t)
            if fixed:
                # thesis 2.9: a wire at offset a shortens by a theta per joint bending towards it
                dx, dy = TENDON_DIRECTIONS[base_name]
                for i in range(1, end + 1):
                    for plane, direction in (("xz", dx), ("yz", dy)):
                        if direction:
                            ten.wrap_joint(f"bend_{plane}_{i:02d}", -a * direction)
            else:
                for site in sites[t]:
                    ten.wrap_site(site)
            act = spec.add_actuator(
                classes.tension, name=t, target=t, trntype=mujoco.mjtTrn.mjTRN_TENDON
            )
            act.set_to_motor()
            act.gear[0] = -1.0  # set_to_motor resets the gear: positive ctrl pulls

    spec.add_numeric(name=SEGMENT_JOINTS_NUMERIC, data=[float(c) for c in counts])
    key = spec.add_key(name="straight")
    key.qpos = [0.0] * (2 * lay.n_segments)
    return spec


def camera_axes(cam: CameraParams) -> np.ndarray:
    """Rotation (3x3, columns = camera x, y, z in world) of a camera looking at its target.

    MuJoCo cameras look along their -z axis with +y up in the image; the image's up is the
    projection of world +z, so ``cam_xz`` shows x to the right and ``cam_yz`` shows y to the right.
    """
    pos = np.asarray(cam.position_m, dtype=float)
    forward = np.asarray(cam.target_m, dtype=float) - pos
    norm = np.linalg.norm(forward)
    if norm <= 0:
        raise ModelError(f"camera {cam.name}: position equals target")
    forward /= norm
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:
        raise ModelError(f"camera {cam.name}: looks straight along z; no up direction")
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.column_stack([right, up, -forward])


def _add_rig(spec: mujoco.MjSpec, params: TwinParams) -> None:
    """Cameras, backdrops, lights and the base clamp, into ``spec``'s world."""
    rig = params.rig
    spec.visual.global_.offwidth = max(c.width_px for c in rig.cameras)
    spec.visual.global_.offheight = max(c.height_px for c in rig.cameras)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.visual.quality.shadowsize = 0
    # capsules as 16 x 8 facets, not 28 x 16: llvmpipe's 4x MSAA render of a stereo pair 44 ->
    # 20 ms, the outline within 2 % of the 0.25 mm radius, the tracker's errors over its 51
    # poses 0.055 / 0.016 mm max / median (were 0.046 / 0.015; docs/decisions.md)
    spec.visual.quality.numslices = 16
    spec.visual.quality.numstacks = 8
    backdrop = spec.add_material(name="backdrop_white", rgba=list(WHITE))
    backdrop.emission = 0.6
    backdrop.specular = 0.0
    clamp = spec.add_material(name="clamp_black", rgba=list(BLACK))
    clamp.specular = 0.0
    rig_class = spec.add_default(
        "rig", spec.default
    )  # backdrops, marks, clamp: seen, never touched
    rig_class.geom.contype = 0
    rig_class.geom.conaffinity = 0
    world = spec.worldbody
    d = rig.backdrop_distance_m
    for cam in rig.cameras:
        rot = camera_axes(cam)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rot.flatten())
        c = world.add_camera(name=cam.name, pos=list(cam.position_m), quat=list(quat))
        c.fovy = cam.fovy_deg
        c.resolution = [cam.width_px, cam.height_px]
        # white backdrop behind the workspace, facing the camera
        forward = -rot[:, 2]
        centre = np.asarray(cam.target_m) + forward * d
        world.add_geom(
            rig_class,
            name=f"backdrop_{cam.name}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(centre),
            quat=list(quat),
            size=[0.5, 0.5, 0.001],
            material="backdrop_white",
        )
        # a black identity mark on the backdrop, at a different image corner per camera, so the
        # tracker can tell a swapped image pair (twin/vision/tracker.py); outside the other view
        a, b = ID_MARK_IMAGE_POSITIONS[cam.name]
        depth = float(np.linalg.norm(np.asarray(cam.target_m) - cam.position_m)) + d
        half_v = math.tan(math.radians(cam.fovy_deg) / 2.0) * depth
        half_u = half_v * cam.width_px / cam.height_px
        mark = centre + rot[:, 0] * (a * half_u) + rot[:, 1] * (b * half_v) - forward * 0.0015
        world.add_geom(
            rig_class,
            name=f"id_mark_{cam.name}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(mark),
            quat=list(quat),
            size=[ID_MARK_SIZE_M / 2.0, ID_MARK_SIZE_M / 2.0, 0.0005],
            material="clamp_black",
        )
        light = world.add_light(name=f"light_{cam.name}", pos=list(cam.position_m))
        light.dir = list(forward)
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.diffuse = [rig.light_intensity] * 3
        light.specular = [0.0, 0.0, 0.0]
        light.castshadow = False
    top = world.add_light(name="light_top", pos=[0.0, 0.0, 0.5])
    top.dir = [0.0, 0.0, -1.0]
    top.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    top.diffuse = [0.2, 0.2, 0.2]
    top.specular = [0.0, 0.0, 0.0]
    top.castshadow = False
    # the black base clamp the tube comes out of (thesis section 2.9: black base)
    world.add_geom(
        rig_class,
        name="base_clamp",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        pos=[0.0, 0.0, -0.005],
        size=[0.004, 0.005, 0],
        material="clamp_black",
    )


def build_scene_spec(params: TwinParams) -> mujoco.MjSpec:
    """The catheter and its rig in one spec (what ``scene.xml`` compiles to)."""
    spec = build_catheter_spec(params)
    spec.modelname = "catheter_scene"
    _add_rig(spec, params)
    return spec


def _rig_only_spec(params: TwinParams) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "catheter_scene"
    _add_rig(spec, params)
    return spec


_HEADER = "<!-- Generated by `catheter-twin model build` from twin/data/params.toml; "
_HEADER += "do not edit. Reference: Veeramani 2009, Table 2.1; models/catheter/README.md -->\n"


def catheter_xml(params: TwinParams) -> str:
    """The text of ``catheter.xml`` for ``params``."""
    return _HEADER + build_catheter_spec(params).to_xml()


def scene_xml(params: TwinParams) -> str:
    """The text of ``scene.xml``: the rig, including ``catheter.xml``."""
    xml = _rig_only_spec(params).to_xml()
    head, sep, rest = xml.partition(">\n")
    if not sep or not head.startswith("<mujoco"):
        raise ModelError("unexpected MJCF text from MjSpec.to_xml")
    return _HEADER + head + sep + '  <include file="catheter.xml"/>\n' + rest


def write_model_files(params: TwinParams, directory: Path = MODEL_DIR) -> list[Path]:
    """Write ``catheter.xml`` and ``scene.xml`` into ``directory``; returns the paths."""
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for name, text in (("catheter.xml", catheter_xml(params)), ("scene.xml", scene_xml(params))):
        path = directory / name
        path.write_text(text, encoding="utf-8")
        out.append(path)
    return out


def compile_scene(params: TwinParams | None = None, path: Path | None = None) -> mujoco.MjModel:
    """Compile the scene from ``params`` (in memory) or from an XML file; errors -> ModelError."""
    try:
        if path is not None:
            return mujoco.MjModel.from_xml_path(str(path))
        if params is None:
            raise ModelError("compile_scene needs params or a path")
        return build_scene_spec(params).compile()
    except ValueError as exc:  # MuJoCo reports XML and compile errors as ValueError
        raise ModelError(f"cannot compile the catheter scene: {exc}") from exc
