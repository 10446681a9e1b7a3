"""The glTF 2.0 scene of an exported material: a tiled plane carrying a metallic-roughness material.

glTF fixes what engines expect: base colour in sRGB, a linear normal map in the OpenGL convention
(+Y up), and occlusion, roughness and metallic packed in one texture's R, G and B. The plane lies
in the XZ plane (glTF is +Y up), one metre per repeat of the texture, with `tiles` repeats along
each side: its UVs run from 0 to `tiles` and the samplers REPEAT. Written with pygltflib.
"""

from __future__ import annotations

import base64
from typing import Mapping

import numpy as np

GLTF_NAME = "material.gltf"
ORM_NAME = "orm.png"
GLTF_NORMAL_NAME = "normal_opengl.png"   # written only when normal.png is in the DirectX convention

# Corners (x, z) of the plane, in the order of their UVs' corners (0, 0), (1, 0), (1, 1), (0, 1):
# u grows along +X and v (which runs down the image) along +Z, so the image's top edge is at −Z.
_CORNERS = np.array([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)], np.float32)
_UV_CORNERS = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], np.float32)
_TRIANGLES = np.array([0, 3, 2, 0, 2, 1], np.uint16)   # counter-clockwise seen from +Y


def orm_image(roughness: np.ndarray, metallic: np.ndarray) -> np.ndarray:
    """The packed (H, W, 3) occlusion-roughness-metallic image. Graphs define no occlusion, so R
    is 1 (unoccluded) rather than a guess derived from height."""
    return np.stack([np.ones_like(roughness), roughness, metallic], axis=-1)


def plane_arrays(tiles: int) -> dict[str, np.ndarray]:
    """Vertex attributes and indices of the plane: `tiles` metres a side, UVs in [0, tiles]."""
    n = len(_CORNERS)
    positions = np.zeros((n, 3), np.float32)
    positions[:, 0], positions[:, 2] = _CORNERS[:, 0] * tiles, _CORNERS[:, 1] * tiles
    normals = np.tile(np.array([0, 1, 0], np.float32), (n, 1))
    # tangent = direction of growing u; w = 1 makes the bitangent n × t = −Z, the image's up
    tangents = np.tile(np.array([1, 0, 0, 1], np.float32), (n, 1))
    return {"POSITION": positions, "NORMAL": normals, "TANGENT": tangents,
            "TEXCOORD_0": _UV_CORNERS * np.float32(tiles), "indices": _TRIANGLES}


def gltf_document(name: str, tiles: int, images: Mapping[str, str]) -> bytes:
    """The .gltf JSON: `images` maps "basecolor", "orm" and "normal" to texture file names
    beside it. The small geometry buffer is embedded as a data URI, so only textures sit beside."""
    import pygltflib as gl

    arrays = plane_arrays(tiles)
    blob, views, accessors = b"", [], []
    kinds = {"POSITION": gl.VEC3, "NORMAL": gl.VEC3, "TANGENT": gl.VEC4, "TEXCOORD_0": gl.VEC2, "indices": gl.SCALAR}
    for key, array in arrays.items():
        is_index = key == "indices"
        views.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=array.nbytes,
                                   target=gl.ELEMENT_ARRAY_BUFFER if is_index else gl.ARRAY_BUFFER))
        accessors.append(gl.Accessor(bufferView=len(views) - 1, componentType=gl.UNSIGNED_SHORT if is_index else gl.FLOAT,
                                     count=len(array), type=kinds[key],
                                     min=np.atleast_1d(array.min(axis=0)).tolist(),   # bounds: required for
                                     max=np.atleast_1d(array.max(axis=0)).tolist()))  # POSITION, kept for all
        blob += array.tobytes()
        blob += b"\0" * (-len(blob) % 4)                   # keep every view 4-byte aligned
    attribute_index = {key: i for i, key in enumerate(arrays)}

    textures = {"basecolor": 0, "orm": 1, "normal": 2}
    document = gl.GLTF2(
        asset=gl.Asset(version="2.0", generator="diffproxy"),
        scene=0, scenes=[gl.Scene(nodes=[0])], nodes=[gl.Node(mesh=0, name=name)],
        meshes=[gl.Mesh(name=name, primitives=[gl.Primitive(
            attributes=gl.Attributes(**{k: attribute_index[k] for k in kinds if k != "indices"}),
            indices=attribute_index["indices"], material=0, mode=gl.TRIANGLES)])],
        materials=[gl.Material(
            name=name,
            pbrMetallicRoughness=gl.PbrMetallicRoughness(
                baseColorTexture=gl.TextureInfo(index=textures["basecolor"]),
                metallicRoughnessTexture=gl.TextureInfo(index=textures["orm"]),
                metallicFactor=1.0, roughnessFactor=1.0),
            normalTexture=gl.NormalMaterialTexture(index=textures["normal"], scale=1.0),
            occlusionTexture=gl.OcclusionTextureInfo(index=textures["orm"], strength=1.0))],
        samplers=[gl.Sampler(magFilter=gl.LINEAR, minFilter=gl.LINEAR_MIPMAP_LINEAR, wrapS=gl.REPEAT, wrapT=gl.REPEAT)],
        images=[gl.Image(uri=images[key], mimeType="image/png") for key in textures],
        textures=[gl.Texture(sampler=0, source=i) for i in textures.values()],
        buffers=[gl.Buffer(byteLength=len(blob),
                           uri="data:application/octet-stream;base64," + base64.b64encode(blob).decode("ascii"))],
        bufferViews=views, accessors=accessors)
    return (document.to_json(indent=2) + "\n").encode("utf-8")
