"""Assembly -> MJCF (dm_control PyMJCF) -> compiled MjModel, with name lookups.

Each module is its own MJCF model (namespace `m<ID>/`) composed by attaching it at a dock
site of its parent. The body tree is a breadth-first spanning tree of the docks taken in
port order from the configuration's centre; where symmetry leaves several equivalent
centres (a ring), the one resting lowest in the planned pose is taken, ties by the host
cable's module (`geometry.resting_root`). So the tree depends on structure, pose and the
host's place only, never on IDs or file order; a dock that closes a loop becomes a weld
equality, in the same structural order. A scene is a `Layout`: one tree per separate robot
(and per spare) plus the welds; a latch event (latches.py) composes a new layout.
"""

from __future__ import annotations

import contextlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf

from conro_mj.errors import InputError, check_number
from conro_mj.robot import geometry
from conro_mj.robot import module as mod
from conro_mj.robot.assembly import Assembly, AssemblyError, robot_of, robots, validate

__all__ = [
    "ASSETS_DIR", "COLLISION_GROUP", "IR_GROUP", "PORT_GROUP", "SCENE_GAP", "VALIDITY_SENSOR",
    "VISUAL_GROUP",
    "Layout", "ModuleHandle", "Robot", "Tree", "build_mjcf", "build_model", "check_friction",
    "compile_layout", "compile_mjcf", "compose", "layout", "module_mjcf",
]

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
ROOT_JOINT = "root"
ENTRY_CHAIN = {
    # entry segment -> [(parent segment, child segment, joint, axis sign)]
    "body": [("body", "passive", "yaw", 1.0), ("body", "active", "pitch", 1.0)],
    "passive": [("passive", "body", "yaw", -1.0), ("body", "active", "pitch", 1.0)],
    "active": [("active", "body", "pitch", -1.0), ("body", "passive", "yaw", 1.0)],
}
JOINT_POS = {"yaw": (mod.YAW_X, 0, 0), "pitch": (mod.PITCH_X, 0, 0)}
JOINT_AXIS = {"yaw": np.array(mod.YAW_AXIS), "pitch": np.array(mod.PITCH_AXIS)}
SEGMENT_MASS = {"passive": mod.PASSIVE_MASS, "body": mod.BODY_MASS, "active": mod.ACTIVE_MASS}
SEGMENT_RGBA = {"passive": (0.85, 0.85, 0.8, 1), "body": (0.2, 0.35, 0.7, 1),
                "active": (0.85, 0.55, 0.15, 1)}
# Geom groups: 0 collision boxes, 1 visual meshes, 3 port faces, 4 IR emitters/receivers.
COLLISION_GROUP, VISUAL_GROUP, PORT_GROUP, IR_GROUP = 0, 1, 3, 4


def namespace(module_id: int) -> str:
    return f"m{module_id}"


def _pose_attrs(t: np.ndarray) -> dict:
    return {"pos": t[:3, 3].tolist(), "quat": geometry.rotation_to_quat(t[:3, :3]).tolist()}


def module_mjcf(module_id: int, entry: str = "body") -> mjcf.RootElement:
    """One module as an MJCF model, its body tree entered through segment `entry`.

    Joint axes are flipped where the tree runs against the module (e.g. body child of
    the passive connector), so yaw/pitch angles mean the same in every variant.
    """
    root = mjcf.RootElement(model=namespace(module_id))
    meshes = {
        seg: root.asset.add("mesh", name=seg, file=mjcf.Asset(
            (ASSETS_DIR / f"{seg}.stl").read_bytes(), ".stl"))
        for seg in mod.SEGMENTS
    }
    bodies = {entry: root.worldbody.add("body", name=entry)}
    for parent, child, joint, sign in ENTRY_CHAIN[entry]:
        b = bodies[parent].add("body", name=child)
        b.add("joint", name=joint, type="hinge", pos=JOINT_POS[joint],
              axis=(sign * JOINT_AXIS[joint]).tolist(), range=mod.joint_range(joint),
              limited=True, armature=mod.JOINT_ARMATURE, damping=mod.JOINT_DAMPING,
              solreflimit=mod.JOINT_LIMIT_SOLREF, solimplimit=mod.JOINT_LIMIT_SOLIMP)
        bodies[child] = b
    for seg, b in bodies.items():
        b.add("geom", name=f"{seg}_box", type="box", group=COLLISION_GROUP,
              size=(np.array(geometry.SEGMENT_SIZE[seg]) / 2).tolist(),
              pos=(geometry.SEGMENT_CENTER_X[seg], 0, 0), mass=SEGMENT_MASS[seg],
              friction=mod.MODULE_FRICTION, solref=mod.CONTACT_SOLREF,
              solimp=mod.CONTACT_SOLIMP, rgba=(*SEGMENT_RGBA[seg][:3], 0.3))
        b.add("geom", name=f"{seg}_mesh", type="mesh", mesh=meshes[seg], group=VISUAL_GROUP,
              contype=0, conaffinity=0, density=0, rgba=SEGMENT_RGBA[seg])
    for port, g in mod.PORT_GEOMETRY.items():
        b = bodies[g.segment]
        b.add("site", name=f"port{port}", type="box", size=(0.0005, 0.01, 0.01),
              group=PORT_GROUP, **_pose_attrs(geometry.face_pose(port)), rgba=(0, 1, 0, 0.5))
        emitter, receiver = mod.ir_sites(port)
        b.add("site", name=f"port{port}_emitter", type="sphere", size=(0.0015,),
              pos=emitter.tolist(), group=IR_GROUP, rgba=(1, 0, 0, 1))
        b.add("site", name=f"port{port}_receiver", type="sphere", size=(0.0015,),
              pos=receiver.tolist(), group=IR_GROUP, rgba=(0, 0, 1, 1))
    for joint in mod.JOINTS:
        # A rate-limited position servo: the activation is the commanded angle, driven by
        # the control (a slew velocity within +-SERVO_SPEED); force kp * (act - q).
        root.actuator.add("general", name=joint, joint=joint, dyntype="integrator",
                          gainprm=[mod.SERVO_KP, 0, 0], biastype="affine",
                          biasprm=[0, -mod.SERVO_KP, 0], ctrllimited=True,
                          ctrlrange=(-mod.SERVO_SPEED, mod.SERVO_SPEED), actlimited=True,
                          actrange=mod.joint_range(joint), forcelimited=True,
                          forcerange=(-mod.SERVO_TORQUE, mod.SERVO_TORQUE))
    return root


@dataclass
class ModuleHandle:
    """Compiled-model indices of one module: bodies, geoms, joints, actuators, sites."""

    id: int
    spare: bool
    body: dict[str, int]
    geom: dict[str, int]
    joint: dict[str, int]
    qpos: dict[str, int]
    dof: dict[str, int]
    actuator: dict[str, int]
    port_site: dict[int, int]
    emitter_site: dict[int, int]
    receiver_site: dict[int, int]


@dataclass
class Robot:
    """A compiled robot: the MJCF, the MjModel, lookups and the initial state (build_model).

    Attributes:
        assembly: the plan it was built from.
        mjcf_model: the PyMJCF root; model: the compiled MjModel.
        root: the module carrying the free joint.
        modules: module id -> ModuleHandle (body, joint, actuator and site indices).
        init_qpos: (nq,) the initial joint state; init_act: (nu,) the servo commands.
        welds: (active, passive) module ids of the docks closed by weld equalities (a
            loop's closing dock, docks latched mid-run).
        layout: what was composed (trees and welds); friction: the floor's.
    """

    assembly: Assembly
    mjcf_model: mjcf.RootElement
    model: mujoco.MjModel
    root: int
    modules: dict[int, ModuleHandle]
    init_qpos: np.ndarray
    welds: list[tuple[int, int]] = field(default_factory=list)
    init_act: np.ndarray | None = None  # servo commands (activations) at the start
    layout: Layout | None = field(default=None, repr=False)  # what was composed (see layout)
    friction: float = mod.FLOOR_FRICTION

    @property
    def docked_ids(self) -> list[int]:
        return [m for m, h in self.modules.items() if not h.spare]

    def module_of_body(self) -> np.ndarray:
        """Array body id -> module id (-1 for world and frames)."""
        owner = np.full(self.model.nbody, -1, dtype=int)
        for m, h in self.modules.items():
            for b in h.body.values():
                owner[b] = m
        return owner

    def save(self, path: str | Path) -> Path:
        """Write the MJCF XML and its meshes (passive.stl, body.stl, active.stl) into path's
        folder; returns the XML path. The XML loads as it is in plain MuJoCo and back into
        PyMJCF (`mjcf.from_path`): see portable_xml. WriteError (one line) if a write fails."""
        from conro_mj.paths import write_files

        path = Path(path)
        with _recursion_for(len(self.modules)):
            xml, files = portable_xml(self.mjcf_model)
        # all or nothing (paths.write_files): a failed write leaves no XML without meshes
        write_files({path: xml} | {path.parent / name: data for name, data in files.items()})
        return path


def check_friction(friction) -> float:
    """The floor's sliding friction as a float; InputError unless a positive finite number
    of at most module.FLOOR_FRICTION_MAX."""
    value = check_number(friction, "friction", low=0, strict=True)
    if value > mod.FLOOR_FRICTION_MAX:
        raise InputError(f"friction must be at most {mod.FLOOR_FRICTION_MAX:g} (beyond it the "
                         f"contacts sink past the physical thresholds), got {value:g}")
    return value


PATH_ATTRIBUTES = {"file", "meshdir", "texturedir", "assetdir"}  # values that are file paths
SCOPE_SEPARATOR = "."  # replaces PyMJCF's "/" in exported names: m2/m7/body -> m2.m7.body


def export_name(name: str, root_name: str) -> str:
    """An MJCF identifier without PyMJCF's scope separator "/" (which mjcf.from_path refuses):
    "m2/m7/" -> "m2.m7", and the root's own default class "/" -> the model's name."""
    name = name.rstrip("/")
    return SCOPE_SEPARATOR.join(name.split("/")) if name else root_name


def portable_xml(root: mjcf.RootElement) -> tuple[str, dict[str, bytes]]:
    """The model's XML with "/"-free identifiers, and its asset files named after what they
    are (a segment mesh is `<segment>.stl`, not a content hash): (xml text, name -> bytes)."""
    import xml.etree.ElementTree as ET

    assets = root.get_assets()
    by_content = {(ASSETS_DIR / f"{seg}.stl").read_bytes(): f"{seg}.stl"
                  for seg in mod.SEGMENTS}
    renamed = {name: by_content.get(data, name) for name, data in assets.items()}
    tree = ET.fromstring(root.to_xml_string())
    model_name = tree.get("model") or "model"
    for el in tree.iter():
        for attr, value in el.attrib.items():
            if attr == "file":
                el.set(attr, renamed.get(value, value))
            elif attr not in PATH_ATTRIBUTES and "/" in value:
                el.set(attr, export_name(value, model_name))
    ET.indent(tree, "  ")
    files = {renamed[name]: data for name, data in assets.items()}
    return ET.tostring(tree, encoding="unicode") + "\n", files


def _scene(name: str, timestep: float = mod.TIMESTEP,
           friction: float = mod.FLOOR_FRICTION) -> mjcf.RootElement:
    """World, floor and light. The floor has contact priority 1, so its own friction (not the
    max with a module's) governs every floor contact."""
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.option.timestep = timestep
    root.option.gravity = mod.GRAVITY
    root.option.integrator = "implicitfast"
    _look(root)
    # A plane collides everywhere; `size` is only the drawn part (10 m x 10 m here, widened
    # for videos from the run's length: record.filmed_floor_half_size).
    root.worldbody.add("geom", name="floor", type="plane", size=(5, 5, 0.05),
                       material="grid", friction=mod.floor_friction(friction), priority=1,
                       solref=mod.CONTACT_SOLREF, solimp=mod.CONTACT_SOLIMP)
    return root


def _look(root: mjcf.RootElement) -> None:
    """What the renderer draws and nothing the physics reads: a sky, a floor whose 0.1 m
    squares (about a module's length) show module-scale motion, and a key light at an angle
    (with shadows) plus a dim headlight, so faces turned up keep their colour."""
    root.visual.headlight.ambient = (0.25, 0.25, 0.25)
    root.visual.headlight.diffuse = (0.35, 0.35, 0.35)
    root.visual.headlight.specular = (0.05, 0.05, 0.05)
    root.visual.quality.shadowsize = 4096
    root.asset.add("texture", name="sky", type="skybox", builtin="gradient", width=64,
                   height=384, rgb1=(0.55, 0.7, 0.9), rgb2=(0.95, 0.97, 1.0))
    root.asset.add("texture", name="grid", type="2d", builtin="checker", mark="edge",
                   width=256, height=256, rgb1=(0.78, 0.78, 0.75), rgb2=(0.70, 0.70, 0.67),
                   markrgb=(0.55, 0.55, 0.52))
    # texuniform: the texture (2 x 2 squares) repeats every 0.2 m of floor, whatever the
    # floor's drawn size
    root.asset.add("material", name="grid", texture="grid", texrepeat=(5, 5),
                   texuniform=True, reflectance=0)
    # trackcom: the light (and its shadow map) follows the robot; steep, as shadow maps
    # on a CPU renderer (llvmpipe) speckle a floor lit at a grazing angle
    root.worldbody.add("light", name="key", pos=(0, 0, 1), dir=(0.12, 0.08, -1.0),
                       mode="trackcom", directional=True, castshadow=True,
                       diffuse=(0.55, 0.55, 0.55), specular=(0.1, 0.1, 0.1))


def _placement(assembly: Assembly, root: int, root_pose: np.ndarray
               ) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """World poses of the robot's modules, the root at `root_pose` (turned by euler_deg, see
    geometry.resting_root), then centred over the origin with the lowest point DROP_HEIGHT up;
    and the corners (k x 3) of its boxes so placed."""
    joints = assembly.joint_angles()
    poses, _ = geometry.module_poses(assembly.configuration(), joints, root, root_pose)
    corners, centres = [], []
    for m, pose in poses.items():
        centres.append(pose[:3, 3])
        for box in geometry.module_boxes(pose, *joints.get(m, (0.0, 0.0))).values():
            corners.append(geometry.box_corners(box.center, box.rotation, box.half))
    lift = mod.DROP_HEIGHT - np.vstack(corners)[:, 2].min()
    shift = np.array([*(-np.mean(centres, axis=0)[:2]), lift])
    for pose in poses.values():
        pose[:3, 3] += shift
    return poses, np.vstack(corners) + shift


def default_timestep(assembly: Assembly) -> float:
    """Physics step for an assembly: module.LARGE_TIMESTEP when nothing closes a loop and the
    host's robot (the first of `robots`) is loop-free with at least LARGE_ROBOT_MODULES
    modules, else module.TIMESTEP (see module.py for why)."""
    parts = robots(assembly)  # validated: each robot is connected, n - 1 docks per tree
    loop_free = len(assembly.docks) == len(assembly.modules) - len(parts)
    if loop_free and len(parts[0]) >= mod.LARGE_ROBOT_MODULES:
        return mod.LARGE_TIMESTEP
    return mod.TIMESTEP


@dataclass(frozen=True)
class Tree:
    """One nested body tree of a scene: module `root` entered through segment `entry`, its
    free joint `joint` placed at the world pose `pose` (4x4) of that segment, and the docks
    nested below it, each parent before its children."""

    root: int
    entry: str
    pose: np.ndarray = field(compare=False, repr=False)
    edges: tuple[geometry.Edge, ...] = ()
    joint: str = ROOT_JOINT

    @property
    def modules(self) -> list[int]:
        return [self.root] + [e.v for e in self.edges]


@dataclass(frozen=True)
class Layout:
    """What `compose` builds: the nested trees (the host's robot first) and the docks held by
    weld equalities instead (a ring's loop-closing dock, a dock latched during a run)."""

    trees: tuple[Tree, ...]
    welds: tuple[geometry.Edge, ...] = ()

    def docks(self) -> list[geometry.Edge]:
        """Every latched dock, nested or welded, as seen from its active side."""
        edges = [e for t in self.trees for e in t.edges] + list(self.welds)
        return [e if e.port_u == mod.ACTIVE_PORT else
                geometry.Edge(e.v, e.port_v, e.u, e.port_u, e.orientation) for e in edges]


SCENE_GAP = 0.1  # m between the boxes of separate robots laid out side by side (along +y)


def _robot_tree(a: Assembly, joint: str
                ) -> tuple[Tree, list[geometry.Edge], list[geometry.Box]]:
    """One robot of a scene: its body tree from the resting centre (see the module docstring),
    its loop-closing docks in structural order, and its collision boxes as placed."""
    config = a.configuration()
    joints = a.joint_angles()
    turn = geometry.transform(geometry.euler_xyz_deg(a.euler_deg))
    root, root_pose = geometry.resting_root(config, joints, turn)
    poses, _ = _placement(a, root, root_pose)
    boxes = [b for m, pose in poses.items()
             for b in geometry.module_boxes(pose, *joints.get(m, (0.0, 0.0))).values()]
    order, tree = geometry.port_order_bfs(geometry.port_adjacency(config), root)
    tree_ports = {p for e in tree for p in ((e.u, e.port_u), (e.v, e.port_v))}
    label = {m: i for i, m in enumerate(order)}
    closing = [c for c in config.connections if (c.a, c.port_a) not in tree_ports]
    welds = [geometry.Edge(c.a, c.port_a, c.b, c.port_b, c.orientation)
             for c in sorted(closing, key=lambda c: (label[c.a], c.port_a))]  # not file order
    return Tree(root, "body", poses[root], tuple(tree), joint), welds, boxes


def _moved(tree: Tree, boxes: list[geometry.Box], t: np.ndarray
           ) -> tuple[Tree, list[geometry.Box]]:
    """A tree and its boxes carried by the world transform `t` (4x4)."""
    boxes = [geometry.Box(t[:3, :3] @ b.center + t[:3, 3], t[:3, :3] @ b.rotation, b.half)
             for b in boxes]
    return Tree(tree.root, tree.entry, t @ tree.pose, tree.edges, tree.joint), boxes


def _corners(boxes: list[geometry.Box]) -> np.ndarray:
    return np.vstack([geometry.box_corners(b.center, b.rotation, b.half) for b in boxes])


def _overlap(a: list[geometry.Box], b: list[geometry.Box]) -> bool:
    """Whether any box of `a` overlaps one of `b` (beyond geometry.OVERLAP_TOLERANCE); only
    pairs whose axis-aligned bounds meet are tested exactly."""
    ca = _corners(a).reshape(len(a), 8, 3)
    cb = _corners(b).reshape(len(b), 8, 3)
    lo_a, hi_a, lo_b, hi_b = ca.min(1), ca.max(1), cb.min(1), cb.max(1)
    meet = np.all((lo_a[:, None] <= hi_b[None]) & (lo_b[None] <= hi_a[:, None]), axis=2)
    return any(geometry.box_penetration(a[i], b[j]) > geometry.OVERLAP_TOLERANCE
               for i, j in zip(*np.nonzero(meet), strict=True))


def layout(assembly: Assembly) -> Layout:
    """The scene an assembly plans: the host's robot centred at the origin, resting on the
    floor; each placed robot where its `place` entry puts it, the others beside the robots
    before them along +y, SCENE_GAP apart; each spare where it is given. AssemblyError when
    placed robots overlap another robot."""
    validate(assembly)
    placed = {p.module: p for p in assembly.place}
    trees, welds, edge_y, kept = [], [], None, []
    for k, ids in enumerate(robots(assembly)):
        part = robot_of(assembly, ids) if k or len(ids) < len(assembly.modules) else assembly
        tree, loops, boxes = _robot_tree(part, ROOT_JOINT)
        if k:  # a free joint per tree, named by the module at its top (one tree each)
            tree = Tree(tree.root, tree.entry, tree.pose, tree.edges, f"free{tree.root}")
        where = next((placed[m] for m in ids if m in placed), None)
        if where is not None:
            t = geometry.transform(geometry.rot_z(math.radians(where.heading_deg)),
                                   [*where.position, 0.0])
            tree, boxes = _moved(tree, boxes, t)
        else:
            if edge_y is not None:  # beside the robots before it
                tree, boxes = _moved(tree, boxes, geometry.transform(
                    None, [0.0, edge_y + SCENE_GAP - _corners(boxes)[:, 1].min(), 0.0]))
            edge_y = float(_corners(boxes)[:, 1].max())
        if assembly.place:
            for other, others in kept:
                if _overlap(boxes, others):
                    raise AssemblyError(f"the robot of module {ids[0]} overlaps the robot of "
                                        f"module {other} (see its place entry)")
            kept.append((ids[0], boxes))
        trees.append(tree)
        welds += loops
    for sp in assembly.spare:
        pose = geometry.transform(geometry.euler_xyz_deg(sp.euler_deg), sp.position)
        trees.append(Tree(sp.id, "body", pose, (), f"spare{sp.id}"))
    return Layout(tuple(trees), tuple(welds))


def compose(lay: Layout, timestep: float = mod.TIMESTEP, friction: float = mod.FLOOR_FRICTION
            ) -> tuple[mjcf.RootElement, dict[int, str]]:
    """The MJCF of a layout: floor, each tree attached dock site by dock site, the welds, and
    no contact between the mating segments of any dock. Returns (mjcf root, module id -> name
    prefix in the compiled model). Attached models nest their namespaces, so module 9 docked
    on module 7 docked on root module 2 is named "m2/m7/m9/..."."""
    scene = _scene("conro_robot", timestep, friction)
    models, frames = {}, []
    for tree in lay.trees:
        entry = {tree.root: tree.entry} | {e.v: geometry.SEGMENT_OF_PORT[e.port_v]
                                           for e in tree.edges}
        for m, seg in entry.items():
            models[m] = module_mjcf(m, seg)
        frame = scene.worldbody.attach(models[tree.root])
        frames.append(frame)
        frame.add("freejoint", name=tree.joint)
        frame.pos, frame.quat = (_pose_attrs(tree.pose)[k] for k in ("pos", "quat"))
        for e in tree.edges:  # parents before children
            seg_u = geometry.SEGMENT_OF_PORT[e.port_u]
            site = models[e.u].find("body", seg_u).add(
                "site", name=f"dock{e.port_u}", group=PORT_GROUP, size=(0.001,),
                **_pose_attrs(geometry.dock_pose(e.port_u, e.orientation, e.port_v)))
            site.attach(models[e.v])
            _exclude(scene, models, e)
    for e in lay.welds:
        seg_u, seg_v = geometry.SEGMENT_OF_PORT[e.port_u], geometry.SEGMENT_OF_PORT[e.port_v]
        attrs = _pose_attrs(geometry.dock_pose(e.port_u, e.orientation, e.port_v))
        scene.equality.add("weld", name=f"loop_m{e.u}p{e.port_u}_m{e.v}p{e.port_v}",
                           body1=models[e.u].find("body", seg_u),
                           body2=models[e.v].find("body", seg_v),
                           relpose=attrs["pos"] + attrs["quat"], solref=mod.LOOP_WELD_SOLREF,
                           solimp=mod.LOOP_WELD_SOLIMP)
        _exclude(scene, models, e)
    _validity_sensors(scene, frames, models, history_samples(timestep))
    _weld_sensors(scene, models, lay.welds, history_samples(timestep))
    prefixes = {m: mm.find("body", "body").full_identifier[: -len("body")]
                for m, mm in models.items()}
    return scene, prefixes


VALIDITY_SENSOR = "validity_"  # name prefix of the sensors the validity report reads


def history_samples(timestep: float) -> int:
    """Readings each validity sensor keeps (MuJoCo's sensor history): one per physics step
    of a servo command period, so Sim can step a whole period in C and still fold in every
    step's reading."""
    return max(1, round(mod.SERVO_COMMAND_PERIOD / timestep))


def _validity_sensors(scene, frames, models, nsample: int) -> None:
    """Sensors MuJoCo evaluates every step for the validity report (physics/validity.py):
    the deepest floor contact, the deepest contact within and between the trees (segments
    of modules), and each joint's violation of its range (negative beyond it, else 0). Each
    keeps its last `nsample` readings (history_samples)."""
    def deepest(name, **match):
        scene.sensor.add("contact", name=VALIDITY_SENSOR + name, data="dist",
                         reduce="mindist", num=1, nsample=nsample, interp="zoh", **match)

    deepest("floor", geom1=scene.worldbody.find("geom", "floor"))
    for i, a in enumerate(frames):
        for j, b in enumerate(frames[i:], start=i):
            deepest(f"modules{i}_{j}", subtree1=a, subtree2=b)
    for m, model in models.items():
        for joint in mod.JOINTS:
            scene.sensor.add("jointlimitpos", name=f"{VALIDITY_SENSOR}limit_m{m}_{joint}",
                             joint=model.find("joint", joint), nsample=nsample, interp="zoh")


WELD_SENSOR = "weldcheck_"  # name prefix of the sensors that measure each weld's opening


def _weld_sensors(scene, models, welds, nsample: int) -> None:
    """Per weld k (in the layout's order): where its passive face is in its active face's
    frame, and how its passive body is turned in its active body's frame, each keeping
    `nsample` readings, from which Sim measures every step's gap and turn without Python
    between the steps."""
    for k, e in enumerate(welds):
        seg_u, seg_v = geometry.SEGMENT_OF_PORT[e.port_u], geometry.SEGMENT_OF_PORT[e.port_v]
        face_u = models[e.u].find("site", f"port{e.port_u}")
        face_v = models[e.v].find("site", f"port{e.port_v}")
        scene.sensor.add("framepos", name=f"{WELD_SENSOR}{k}_gap", objtype="site",
                         objname=face_v, reftype="site", refname=face_u, nsample=nsample,
                         interp="zoh")
        scene.sensor.add("framequat", name=f"{WELD_SENSOR}{k}_turn", objtype="body",
                         objname=models[e.v].find("body", seg_v), reftype="body",
                         refname=models[e.u].find("body", seg_u), nsample=nsample,
                         interp="zoh")


def build_mjcf(assembly: Assembly, timestep: float | None = None,
               friction: float | None = None) -> tuple[mjcf.RootElement, int, dict, list]:
    """Compose the scene an assembly plans (see `layout` and `compose`).

    Returns (mjcf root, root module id, module id -> name prefix in the compiled model,
    welded docks as (u, v)). `timestep` None: see default_timestep; `friction` None:
    module.FLOOR_FRICTION (the floor's sliding friction)."""
    friction = mod.FLOOR_FRICTION if friction is None else check_friction(friction)
    lay = layout(assembly)
    scene, prefixes = compose(lay, default_timestep(assembly) if timestep is None else timestep,
                              friction)
    return scene, lay.trees[0].root, prefixes, [(e.u, e.v) for e in lay.welds]


def _exclude(scene, models, e: geometry.Edge) -> None:
    """No contact between the two mating segments of a dock (their faces touch)."""
    seg_u, seg_v = geometry.SEGMENT_OF_PORT[e.port_u], geometry.SEGMENT_OF_PORT[e.port_v]
    scene.contact.add("exclude", body1=models[e.u].find("body", seg_u),
                      body2=models[e.v].find("body", seg_v))


def compile_mjcf(scene: mjcf.RootElement) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(scene.to_xml_string(), assets=scene.get_assets())


def build_model(assembly: Assembly, timestep: float | None = None,
                friction: float | None = None) -> Robot:
    """Validate, compose and compile an assembly; the result has the initial state ready.

    Args:
        assembly: the robot to build (validated again here).
        timestep: the physics step in seconds; None picks default_timestep(assembly).
        friction: the floor's sliding friction; None is module.FLOOR_FRICTION (0.3).

    Returns:
        A Robot: the compiled MjModel, its PyMJCF model, per-module handles (body, joint,
        actuator and site indices) and the initial qpos (nq,) and act (nu,).

    Raises:
        AssemblyError: the assembly is invalid (overlap, loop that does not close, ...).
        InputError: `friction` is not a positive finite number.
    """
    friction = mod.FLOOR_FRICTION if friction is None else check_friction(friction)
    lay = layout(assembly)
    timestep = default_timestep(assembly) if timestep is None else timestep
    qpos_of = {m: dict(zip(mod.JOINTS, a, strict=True))
               for m, a in assembly.joint_angles().items()}
    robot = compile_layout(lay, assembly, timestep, friction, qpos_of)
    if assembly.spare:
        _check_spares(robot, {s.id for s in assembly.spare})
    return robot


def _check_spares(robot: Robot, spares: set[int]) -> None:
    """AssemblyError when a spare module, placed where its entry says, overlaps another
    module (deeper than geometry.OVERLAP_TOLERANCE), by MuJoCo's own collision test at the
    initial state: a spare's world pose is not known to the plan's validation."""
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.init_qpos
    mujoco.mj_forward(robot.model, data)
    owner = robot.module_of_body()
    for c in data.contact[:data.ncon]:
        pair = sorted(int(owner[robot.model.geom_bodyid[g]]) for g in (c.geom1, c.geom2))
        if (pair[0] >= 0 and pair[0] != pair[1] and set(pair) & spares
                and c.dist < -geometry.OVERLAP_TOLERANCE):
            raise AssemblyError(f"modules {pair[0]} and {pair[1]} overlap in space (a spare "
                                "module lies where it is given, in world coordinates)")


def _depth(tree: Tree) -> int:
    """Modules on the longest nested path of a tree, its root included."""
    depth = {tree.root: 1}
    for e in tree.edges:  # parents before children
        depth[e.v] = depth[e.u] + 1
    return max(depth.values())


@contextlib.contextmanager
def _recursion_for(depth: int):
    """PyMJCF recurses through nested attachments, about six frames per module (a 200-module
    chain from one end passes Python's default limit of 1000): room for `depth` modules
    nested (any bound on it, such as the number of modules)."""
    before = sys.getrecursionlimit()
    sys.setrecursionlimit(max(before, 1000 + 20 * depth))
    try:
        yield
    finally:
        sys.setrecursionlimit(before)


def compile_layout(lay: Layout, assembly: Assembly, timestep: float, friction: float,
                   angles: dict[int, dict[str, float]]) -> Robot:
    """Compose and compile a layout into a Robot whose initial state has the trees at their
    poses, the joints at `angles` (rad, module -> joint -> angle; missing: 0) and the servo
    commands there too. `assembly` is the scene's plan (its host cable, its module types)."""
    depth = max(_depth(t) for t in lay.trees)
    try:
        with _recursion_for(depth):
            scene, prefixes = compose(lay, timestep, friction)
            # The initial-state keyframe is declared before the one compile, at its known
            # size (a free joint per tree, two hinges and two servo activations per module),
            # and filled in below both in the compiled model and in the MJCF `save` writes.
            n_modules = len(prefixes)
            key = scene.keyframe.add("key", name="init",
                                     qpos=[0.0] * (7 * len(lay.trees) + 2 * n_modules),
                                     act=[0.0] * (2 * n_modules))
            model = compile_mjcf(scene)
    except ValueError as e:
        if "XML_ELEMENT_DEPTH_EXCEEDED" not in str(e):
            raise
        raise AssemblyError(f"the robot's body tree nests {depth} modules deep from its root "
                            "module, deeper than MuJoCo's XML parser takes (a chain is rooted "
                            "near its middle: chains of 244 modules build, of 248 do not)"
                            ) from None
    host = assembly.host.module if assembly.host is not None else lay.trees[0].root
    on_robot = next(set(t.modules) for t in lay.trees if host in t.modules)
    joined = True
    while joined:  # welds join trees into one robot
        joined = False
        for t in lay.trees:
            ids = set(t.modules)
            if not ids <= on_robot and any({e.u, e.v} & on_robot and {e.u, e.v} & ids
                                           for e in lay.welds):
                on_robot |= ids
                joined = True
    # body-tree order: what iterates over modules sums in an ID-free order
    handles = {m: _handle(model, m, prefix, m not in on_robot) for m, prefix in prefixes.items()}
    qpos = model.qpos0.copy()  # the free joints' poses; hinges at zero
    for m, joints in angles.items():
        for j, a in joints.items():
            qpos[handles[m].qpos[j]] = a
    act = np.zeros(model.na)  # servo commands start at the initial joint angles
    for h in handles.values():
        for j in mod.JOINTS:
            act[model.actuator_actadr[h.actuator[j]]] = qpos[h.qpos[j]]
    key.qpos, key.act = qpos.tolist(), act.tolist()
    model.key_qpos[0], model.key_act[0] = qpos, act
    return Robot(assembly, scene, model, lay.trees[0].root, handles, qpos,
                 [(e.u, e.v) for e in lay.welds], act, lay, float(friction))


def _handle(model: mujoco.MjModel, m: int, ns: str, spare: bool) -> ModuleHandle:
    def idx(kind, name):
        i = mujoco.mj_name2id(model, kind, ns + name)
        if i < 0:
            raise KeyError(f"{ns}{name} not in model")
        return i

    joint = {j: idx(mujoco.mjtObj.mjOBJ_JOINT, j) for j in mod.JOINTS}
    return ModuleHandle(
        id=m,
        spare=spare,
        body={s: idx(mujoco.mjtObj.mjOBJ_BODY, s) for s in mod.SEGMENTS},
        geom={s: idx(mujoco.mjtObj.mjOBJ_GEOM, f"{s}_box") for s in mod.SEGMENTS},
        joint=joint,
        qpos={j: int(model.jnt_qposadr[i]) for j, i in joint.items()},
        dof={j: int(model.jnt_dofadr[i]) for j, i in joint.items()},
        actuator={j: idx(mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in mod.JOINTS},
        port_site={p: idx(mujoco.mjtObj.mjOBJ_SITE, f"port{p}") for p in mod.PORTS},
        emitter_site={p: idx(mujoco.mjtObj.mjOBJ_SITE, f"port{p}_emitter") for p in mod.PORTS},
        receiver_site={p: idx(mujoco.mjtObj.mjOBJ_SITE, f"port{p}_receiver") for p in mod.PORTS},
    )
