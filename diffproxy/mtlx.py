"""The MaterialX document of an exported material, built with the MaterialX Python API and
validated against the standard libraries before it is written.

A `standard_surface` whose inputs are `image` nodes reading the exported PNGs, plus a
displacement shader driven by the height map.
"""

from __future__ import annotations

import functools
from pathlib import Path

from .errors import DiffproxyError
from .render import NormalConvention

DEFAULT_HEIGHT_SCALE = 0.02


def xml_name(text: str) -> str:
    """A valid MaterialX element name from a free-form title."""
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in Path(text).stem) or "material"
    return f"M_{name}"


def materialx_document(normal_convention: NormalConvention = "opengl", height_scale: float = DEFAULT_HEIGHT_SCALE,
                       name: str = "material") -> bytes:
    """The document's XML, for maps whose normal.png is in `normal_convention`.

    MaterialX normal maps are tangent-space with +Y up (the OpenGL convention), so a DirectX map is
    read through 1 − g before the `normalmap` node. Roughness maps directly to specular_roughness:
    both square it into the GGX α. Base colour is read as `srgb_texture`, the data maps raw.
    Raises a `DiffproxyError` if the document does not validate (a bug, never a user's file).
    """
    import MaterialX as mx

    doc = mx.createDocument()

    def image(map_name: str, out_type: str) -> "mx.Node":
        node = doc.addNode("image", f"{map_name}_image", out_type)
        file_input = node.setInputValue("file", f"{map_name}.png", "filename")
        if out_type == "color3":
            file_input.setColorSpace("srgb_texture")
        node.setInputValue("uaddressmode", "periodic", "string")
        node.setInputValue("vaddressmode", "periodic", "string")
        return node

    def connect(node: "mx.Node", input_name: str, source: "mx.Node") -> None:
        node.addInput(input_name, source.getType()).setConnectedNode(source)

    basecolor, roughness, metallic = image("basecolor", "color3"), image("roughness", "float"), image("metallic", "float")
    normal = image("normal", "vector3")
    if normal_convention == "directx":
        flip = doc.addNode("multiply", "normal_flip_y", "vector3")
        connect(flip, "in1", normal)
        flip.setInputValue("in2", mx.Vector3(1, -1, 1))
        normal = doc.addNode("add", "normal_opengl", "vector3")
        connect(normal, "in1", flip)
        normal.setInputValue("in2", mx.Vector3(0, 1, 0))
    normal_map = doc.addNode("normalmap", "normal_map", "vector3")
    connect(normal_map, "in", normal)
    height = image("height", "float")
    displacement = doc.addNode("displacement", "height_displacement", "displacementshader")
    connect(displacement, "displacement", height)
    displacement.setInputValue("scale", float(height_scale))

    surface = doc.addNode("standard_surface", "surface", "surfaceshader")
    surface.setInputValue("base", 1.0)
    connect(surface, "base_color", basecolor)
    connect(surface, "specular_roughness", roughness)
    connect(surface, "metalness", metallic)
    connect(surface, "normal", normal_map)
    material = doc.addNode("surfacematerial", name, "material")
    connect(material, "surfaceshader", surface)
    connect(material, "displacementshader", displacement)

    validate_document(doc)
    return mx.writeToXmlString(doc).encode("utf-8")


def validate_document(doc) -> None:
    """Validate `doc` with the standard node definitions imported (then drop them again)."""
    import MaterialX as mx

    checked = mx.createDocument()
    checked.copyContentFrom(doc)
    checked.importLibrary(_standard_libraries())
    ok, message = checked.validate()
    if not ok:
        raise DiffproxyError(f"the MaterialX document does not validate: {message.strip()}")


@functools.cache
def _standard_libraries():
    """The MaterialX standard data libraries, loaded once per process (they take a moment)."""
    import MaterialX as mx

    lib = mx.createDocument()
    mx.loadLibraries(mx.getDefaultDataLibraryFolders(), mx.getDefaultDataSearchPath(), lib)
    return lib
