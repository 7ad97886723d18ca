"""``check_drone_xml``: does a drone MJCF meet the contract of ``uavfire.dynamics``?

Run on a user's ``drone_xml`` before the scene is built, so that every failure is one
ValueError naming the file and what is wrong, not a KeyError deep in the controller.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import mujoco
import numpy as np

from uavfire.dynamics.quadrotor import ROTORS, QuadrotorDynamics
from uavfire.fileio import InputFileError, check_input_file
from uavfire.validation import Number

THRUST_ACTUATORS = tuple(f"thrust_{r}" for r in ROTORS)
# The scene's contact bits: fires and the arena's faces are contype 2 / conaffinity 1.
WORLD_CONTYPE, WORLD_CONAFFINITY = 2, 1
GRAVITY = 9.81
MIN_THRUST_TO_WEIGHT = 1.7
"""Below it the cascaded controller still hovers and cruises, but under hard random commands
its geofence (which brakes at the nominal acceleration limits) was overshot: measured on a
3 kg F450 variant, scenario 6, 300 random steps — 4 boundary crashes at 1.3 and at 1.5, none
at 1.7 and above."""


DRONE_MASS = Number(0.001, 100.0)
"""kg: a 1 g micro drone to a 100 kg heavy lifter (Crazyflie 2: 0.027, F450: 1.5)."""
ROTOR_THRUST = Number(0.0, 2000.0, low_open=True)
"""N: each rotor's top thrust (``ctrlrange``'s upper end; Crazyflie 2: 0.16, F450: 8)."""


def _collides_with_world(contype: int, conaffinity: int) -> bool:
    return bool(contype & WORLD_CONAFFINITY or WORLD_CONTYPE & conaffinity)


def check_drone_xml(path: str | os.PathLike) -> Path:
    """The resolved path of a drone MJCF that meets the contract; else a ValueError."""
    path = Path(path).expanduser()

    def fail(problem: str) -> ValueError:
        return ValueError(f"drone_xml {str(path)!r}: {problem}")

    if not os.path.lexists(path):
        raise fail("no such file")
    try:  # a regular file of sane size: not a pipe, a device, a folder or a link loop
        check_input_file(path, "drone_xml", limit="xml")
    except (InputFileError, FileNotFoundError) as error:
        raise ValueError(str(error)) from None
    try:
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as error:
        raise fail(f"not XML ({error})") from None
    except OSError as error:
        raise fail(f"cannot be read ({error})") from None
    if root.tag != "mujoco":
        raise fail(f"not an MJCF file (root element <{root.tag}>, expected <mujoco>)")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
        for key in list(spec.keys):
            spec.delete(key)  # keyframes are optional and the scene drops them
        model = spec.compile()
    except ValueError as error:
        raise fail(f"MuJoCo cannot compile it: {str(error).strip()}") from None

    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "drone")
    if body < 0:
        raise fail("no body named 'drone'")
    if model.body_parentid[body] != 0:
        raise fail("body 'drone' must be a direct child of <worldbody>")
    joint = model.body_jntadr[body]
    if model.body_jntnum[body] != 1 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
        raise fail("body 'drone' must have exactly one joint, a <freejoint/>")
    if not np.allclose(model.body_quat[body], (1.0, 0.0, 0.0, 0.0)):
        raise fail("body 'drone' must not be rotated: its frame is the flight frame (x forward, z up)")
    others = [model.body(b).name or f"#{b}" for b in range(1, model.nbody) if model.body_rootid[b] != body]
    world_geoms = [model.geom(g).name or f"#{g}" for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
    if others or world_geoms:
        raise fail(
            "<worldbody> may hold only the body 'drone' (the scene attaches the whole file once per "
            f"drone); found other bodies {others} and world geoms {world_geoms}"
        )

    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "collision_box")
    if box < 0:
        raise fail("no geom named 'collision_box'")
    if model.geom_bodyid[box] != body or model.geom_type[box] != mujoco.mjtGeom.mjGEOM_BOX:
        raise fail("'collision_box' must be a box geom of body 'drone'")
    if not np.allclose(model.geom_size[box], model.geom_size[box, 0]):
        raise fail(f"'collision_box' must be a cube (half sizes {model.geom_size[box].tolist()})")
    box_contype, box_conaffinity = int(model.geom_contype[box]), int(model.geom_conaffinity[box])
    if not _collides_with_world(box_contype, box_conaffinity):
        raise fail(
            "'collision_box' does not collide with fires and walls (contype 2 / conaffinity 1): "
            'give it contype="1" conaffinity="2" as f450.xml does'
        )
    if box_contype & box_conaffinity:
        raise fail(
            "'collision_box' would collide with the other drones' boxes; use contype=\"1\" "
            'conaffinity="2" as f450.xml does'
        )
    touching = [
        model.geom(g).name or f"#{g}"
        for g in range(model.ngeom)
        if g != box
        and model.geom_bodyid[g] != 0
        and _collides_with_world(int(model.geom_contype[g]), int(model.geom_conaffinity[g]))
    ]
    if touching:
        raise fail(
            f"only 'collision_box' may collide, but geoms {touching} would touch fires or walls "
            'unseen by the crash check: give them contype="0" conaffinity="0"'
        )

    names = [model.actuator(a).name for a in range(model.nu)]
    if sorted(names) != sorted(THRUST_ACTUATORS):
        raise fail(
            f"needs exactly four thrust <motor> actuators {list(THRUST_ACTUATORS)} on sites of body "
            f"'drone'; found actuators {names}"
        )
    for name in THRUST_ACTUATORS:
        actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        site = model.actuator_trnid[actuator, 0]
        if model.actuator_trntype[actuator] != mujoco.mjtTrn.mjTRN_SITE:
            raise fail(f"actuator {name!r} must act on a site (site=...)")
        if model.site_bodyid[site] != body:
            raise fail(f"actuator {name!r}: its site must belong to body 'drone' itself")
        if (
            model.actuator_gaintype[actuator] != mujoco.mjtGain.mjGAIN_FIXED
            or model.actuator_biastype[actuator] != mujoco.mjtBias.mjBIAS_NONE
            or model.actuator_dyntype[actuator] != mujoco.mjtDyn.mjDYN_NONE
            or model.actuator_gainprm[actuator, 0] != 1.0
        ):
            raise fail(f"actuator {name!r} must be a plain <motor> (force = gear × ctrl, no dynamics)")
        gear = model.actuator_gear[actuator]
        if gear[2] <= 0 or np.any(gear[[0, 1, 3, 4]] != 0):
            raise fail(
                f"actuator {name!r}: gear must be (0 0 k 0 0 ±yaw), thrust along the site's z, k > 0; "
                f"got {gear.tolist()}"
            )
        low, high = (float(x) for x in model.actuator_ctrlrange[actuator])
        if not model.actuator_ctrllimited[actuator] or low < 0 or high <= low:
            raise fail(f"actuator {name!r} needs ctrlrange='0 max_thrust' (N), got {[low, high]}")

    actuators = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in THRUST_ACTUATORS]
    allocation = QuadrotorDynamics._allocation(model, body, np.array(actuators))
    if np.linalg.matrix_rank(allocation, tol=1e-12 * max(1.0, np.abs(allocation).max())) < 4:
        raise fail(
            "the rotors cannot control roll, pitch, yaw and thrust independently (singular allocation: "
            "check the rotor sites' positions and the yaw signs in gear[5])"
        )
    mass = float(model.body_subtreemass[body])
    if not DRONE_MASS.accepts(mass):
        raise fail(f"the drone's mass must be {DRONE_MASS.bounds()} kg, got {mass:.4g}")
    ranges = model.actuator_ctrlrange[actuators]
    if not all(ROTOR_THRUST.accepts(float(top)) for top in ranges[:, 1]):
        raise fail(f"each rotor's top thrust must be {ROTOR_THRUST.bounds()} N, got {ranges[:, 1].tolist()}")
    weight = model.body_subtreemass[body] * GRAVITY
    hover = np.linalg.solve(allocation, [weight, 0.0, 0.0, 0.0])
    thrust_to_weight = float(allocation[0] @ ranges[:, 1]) / weight
    if (
        np.any(hover < ranges[:, 0])
        or np.any(hover >= ranges[:, 1])
        or thrust_to_weight < MIN_THRUST_TO_WEIGHT
    ):
        raise fail(
            f"the rotors are too weak: thrust-to-weight {thrust_to_weight:.2f} "
            f"({model.body_subtreemass[body]:.4g} kg; hover needs {np.round(hover, 4).tolist()} N per rotor, "
            f"ctrlrange {ranges.tolist()}); the controller needs at least {MIN_THRUST_TO_WEIGHT}"
        )

    from dm_control import mjcf

    try:
        mjcf.from_path(str(path))
    except Exception as error:  # dm_control raises many kinds; each means "cannot compose it".
        raise fail(f"dm_control.mjcf cannot load it (the scene composes drones with it): {error}") from None
    return path.resolve()
