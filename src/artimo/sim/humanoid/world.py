"""The world the skeleton humanoid stands in: physics options, the floor, its textures and the light."""

from __future__ import annotations

import mujoco

from artimo.sim.constants import GRAVITY
from artimo.sim.humanoid.config import HumanoidConfig

__all__ = ["world_spec"]


def world_spec(config: HumanoidConfig) -> mujoco.MjSpec:
    """A spec with the physics options, the floor, its textures and the light, and no body yet."""
    spec = mujoco.MjSpec()
    spec.modelname = "artimo_humanoid"
    spec.compiler.degree = False  # ranges and angles in radians (the default True freezes joints)
    spec.option.timestep = config.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{config.integrator.upper()}")
    spec.option.iterations = config.iterations
    spec.option.impratio = config.impratio
    spec.option.noslip_iterations = config.noslip_iterations
    if config.elliptic_cone:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    tex = spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=[0.75, 0.78, 0.8],
        rgb2=[0.55, 0.58, 0.62],
    )
    mat = spec.add_material(name="grid", texrepeat=[2.0, 2.0], texuniform=True, reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     width=512, height=3072, rgb1=[0.62, 0.72, 0.84], rgb2=[0.1, 0.12, 0.16])
    # the light follows the body and its shadow map covers 0.3 x the model's extent around it: a map over
    # the whole 100 m floor left shadow-acne shards near the horizon
    spec.worldbody.add_light(pos=[0.0, 0.0, 6.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                              mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)
    spec.visual.map.shadowclip = 0.3
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50.0, 50.0, 0.1],
                            material="grid", friction=[config.friction, config.torsional_friction, 0.0001],
                            contype=1, conaffinity=1, condim=config.condim, solref=list(config.sole_solref))
    return spec
