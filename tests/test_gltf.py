"""glTF export: loaded back with pygltflib (material, textures, accessors and their bounds), the
packed ORM texture, tiling, and the Khronos validator when it is installed (npm gltf-validator)."""

import base64
import json
import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image

from diffproxy.export import export_material
from diffproxy.gltf import orm_image, plane_arrays
from diffproxy.graph import load_graph
from diffproxy.graph.examples import EXAMPLES_DIR

gl = pytest.importorskip("pygltflib")

GRAPH = EXAMPLES_DIR / "red_brick.json"
ROOT = GRAPH.parent.parent


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("gltf")
    export_material(load_graph(GRAPH), out / "gl", res=16, tile_count=3)
    export_material(load_graph(GRAPH), out / "dx", res=16, tile_count=1, normal_convention="directx")
    return out


def accessor_array(doc: "gl.GLTF2", index: int) -> np.ndarray:
    accessor = doc.accessors[index]
    view = doc.bufferViews[accessor.bufferView]
    blob = base64.b64decode(doc.buffers[view.buffer].uri.split(",", 1)[1])
    dtype = {gl.FLOAT: np.float32, gl.UNSIGNED_SHORT: np.uint16}[accessor.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[accessor.type]
    start = view.byteOffset + accessor.byteOffset
    return np.frombuffer(blob[start:start + view.byteLength], dtype).reshape(accessor.count, width)


def test_gltf_material_textures_and_samplers(exported):
    doc = gl.GLTF2().load(str(exported / "gl" / "material.gltf"))
    assert doc.asset.version == "2.0" and len(doc.materials) == 1
    material = doc.materials[0]
    pbr = material.pbrMetallicRoughness
    uri = [doc.images[doc.textures[i].source].uri for i in range(len(doc.textures))]
    assert uri[pbr.baseColorTexture.index] == "basecolor.png"
    assert uri[pbr.metallicRoughnessTexture.index] == uri[material.occlusionTexture.index] == "orm.png"
    assert uri[material.normalTexture.index] == "normal.png"                    # OpenGL already
    assert pbr.metallicFactor == pbr.roughnessFactor == 1.0
    for u in uri:
        assert (exported / "gl" / u).is_file()
    assert all(s.wrapS == s.wrapT == gl.REPEAT for s in doc.samplers)
    dx = gl.GLTF2().load(str(exported / "dx" / "material.gltf"))
    assert dx.images[dx.textures[dx.materials[0].normalTexture.index].source].uri == "normal_opengl.png"


def test_gltf_plane_accessors_counts_bounds_and_tiling(exported):
    doc = gl.GLTF2().load(str(exported / "gl" / "material.gltf"))
    primitive = doc.meshes[doc.nodes[doc.scenes[doc.scene].nodes[0]].mesh].primitives[0]
    attributes = {k: getattr(primitive.attributes, k) for k in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0")}
    for index in attributes.values():
        accessor, values = doc.accessors[index], accessor_array(doc, index)
        assert accessor.count == 4
        np.testing.assert_array_equal(values.min(axis=0), accessor.min)
        np.testing.assert_array_equal(values.max(axis=0), accessor.max)
    assert doc.accessors[attributes["POSITION"]].min == [-1.5, 0.0, -1.5]          # 3 m for 3 tiles
    assert doc.accessors[attributes["TEXCOORD_0"]].max == [3.0, 3.0]
    indices = accessor_array(doc, primitive.indices)[:, 0]
    assert doc.accessors[primitive.indices].count == 6 and sorted(set(indices)) == [0, 1, 2, 3]
    positions = accessor_array(doc, attributes["POSITION"])
    for a, b, c in indices.reshape(2, 3):                                          # both faces look up (+Y)
        assert np.cross(positions[b] - positions[a], positions[c] - positions[a])[1] > 0


def test_plane_uvs_follow_its_positions_and_tangent():
    arrays = plane_arrays(2)
    du = arrays["TEXCOORD_0"][1] - arrays["TEXCOORD_0"][0]
    dx = arrays["POSITION"][1] - arrays["POSITION"][0]
    assert du[0] > 0 and du[1] == 0 and dx[0] > 0 and np.dot(dx, arrays["TANGENT"][0, :3]) > 0  # u along +X
    normal, tangent = arrays["NORMAL"][0], arrays["TANGENT"][0]
    bitangent = np.cross(normal, tangent[:3]) * tangent[3]
    dv = arrays["POSITION"][3] - arrays["POSITION"][0]                  # v grows down the image
    assert np.dot(bitangent, dv) < 0                                    # so the bitangent is the image's up


def test_orm_packs_white_occlusion_roughness_and_metallic(exported):
    with Image.open(exported / "gl" / "orm.png") as im:
        orm = np.asarray(im)
    with Image.open(exported / "gl" / "roughness.png") as r, Image.open(exported / "gl" / "metallic.png") as m:
        np.testing.assert_array_equal(orm[..., 1], np.asarray(r))
        np.testing.assert_array_equal(orm[..., 2], np.asarray(m))
    assert (orm[..., 0] == 255).all()
    packed = orm_image(np.full((2, 2), 0.25, np.float32), np.zeros((2, 2), np.float32))
    assert packed.shape == (2, 2, 3) and packed[0, 0].tolist() == [1.0, 0.25, 0.0]


VALIDATE_JS = """
const fs = require('fs'), path = require('path'), validator = require('gltf-validator');
const file = process.argv[1];
validator.validateBytes(new Uint8Array(fs.readFileSync(file)), {uri: file,
  externalResourceFunction: (uri) => new Promise((ok, no) => fs.readFile(
    path.join(path.dirname(file), decodeURIComponent(uri)), (e, d) => e ? no(e.toString()) : ok(new Uint8Array(d))))})
  .then((report) => console.log(JSON.stringify(report.issues)), (e) => { console.error(String(e)); process.exit(1); });
"""


def _validator_available() -> bool:
    if shutil.which("node") is None:
        return False
    found = subprocess.run(["node", "-e", "require.resolve('gltf-validator')"], cwd=ROOT, capture_output=True)
    return found.returncode == 0


@pytest.mark.skipif(not _validator_available(), reason="the Khronos glTF validator (npm install gltf-validator) is absent")
@pytest.mark.parametrize("variant", ["gl", "dx"])
def test_khronos_validator_finds_no_issue(exported, variant):
    proc = subprocess.run(["node", "-e", VALIDATE_JS, str(exported / variant / "material.gltf")], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    issues = json.loads(proc.stdout)
    assert issues["numErrors"] == issues["numWarnings"] == 0, issues["messages"]
    assert issues["numInfos"] == 0, issues["messages"]
